"""The rank oracle of the paper's ADL (:func:`psrverify.psr.discovery.adl.adl`): each
round's rank of D, its core histories and core tests, exact.

D = B U^T, with B the rows b0 T_h and U the rows u_t (the technique of complete
discovery, incrementally across rounds).

1. *Choice*, modulo a small prime p: the residues of every b_h and u_t are
   memoised across rounds (each new one is its parent times one step), bases
   of the row spans of B and U are chosen earliest first, and the core rows
   and columns are the earliest independent rows of ``B_basis U_basis^T`` and
   of its transpose (a row of D is independent of the rows before it only if
   its belief is, so greedy selection over the belief basis is greedy
   selection over all of D's rows; likewise for tests).  Across rounds, a row
   that modulo p was dependent on the rows before it in an earlier round, all
   of which come before it again, is dependent again and is not reduced: each
   round's histories are the previous ones reordered (the new core rows move
   forward) plus the extensions of the new core rows, so a round reduces
   little more than the previous basis and those extensions.  When one basis
   is all of the n states, the core rows (or columns) are all of the other
   basis, as the elimination would find.
2. *Certificate*, exactly: a round's histories are G ∪ G·(a, o) for the
   previous core histories G (G = {ε} in round 1).  That every row of B lies
   in the span of the chosen basis S (independent modulo p, hence over Q) is
   proven with an exact integer kernel N of S (:mod:`psrverify.psr.certify.spans`):
   the extensions ``g T_ao`` of a generator g are checked all at once as
   ``g T_ao N = 0``.  Rows proven in an earlier round need no proof again: once
   the rows X of an earlier round are proven in the span of its basis S_j, and X
   is among this round's rows, it is enough that S_j and the rows outside X lie
   in the span of S — so a round proves the extensions of its new core rows
   only.  The products ``g T_ao N`` and ``v N`` are checked modulo pairwise
   coprime primes whose product exceeds a bound on their integer entries
   (``|g|_1 · max row |T|_1 · max |N|``).  The same for U (round 1 has only the
   one-step tests T_ao 1).  The modular core choice gives a lower bound on
   rank D; upper bounds, cheapest first: n, the rank of the whole
   system-dynamics matrix when complete discovery has already certified it (D
   is a submatrix of it; ADL never runs it), the certified dim span B, the
   certified dim span U, and finally the exact rank of the small integer matrix
   ``B_basis U_basis^T``; the round is certified when they meet, and only the
   spans the met bound needs are proven.  Only the vectors of bases, cores and
   generators are ever computed exactly, each from its exact parent by a sparse
   product.
3. If a certificate fails (an unlucky prime), the round is repeated with
   another prime.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import sparse

from psrverify.errors import DiscoveryError
from psrverify.linalg import (
    SMALL_PRIMES,
    BlockEchelonMod,
    ExactMatrix,
    matmul_mod_p,
    sparse_mod_p,
    sparse_residues,
)
from psrverify.pomdp import POMDP, Encoded
from psrverify.psr.certify.adl_vectors import Entries, ExactSteps, Memo
from psrverify.psr.certify.spans import Spans
from psrverify.psr.discovery.closure import cached_basis

__all__ = ["ExactADL"]

#: (rank, core histories, core tests) of one round.
_Round = tuple[int, list[Encoded], list[Encoded]]


class _Choice:
    """Earliest-first bases modulo p of one side's rows, remembering the previous round.

    A row found dependent on the rows before it, all of which come before it again, is
    dependent again (the same residues) and is left out of the elimination.  When the
    previous rows all come first and every dependent one is such a row, the previous
    basis is chosen again whole (an independent set spanning them all) and only the
    rows after them are reduced, on the previous echelon form.
    """

    def __init__(self, memo: Memo, n: int, p: int) -> None:
        self.memo = memo
        self.n = n
        self.p = p
        self._last: tuple[list[Encoded], set[Encoded], BlockEchelonMod] | None = None

    def _known(self, labels: list[Encoded], where: dict[Encoded, int]) -> tuple[set[int], bool]:
        """Positions of the previous round's rows that are dependent again, and whether
        every previous row is present and every dependent one among them."""
        assert self._last is not None
        old, chosen, _ = self._last
        positions = np.fromiter((where.get(x, -1) for x in old), dtype=np.int64, count=len(old))
        dependent = np.fromiter((x not in chosen for x in old), dtype=bool, count=len(old))
        gone = np.flatnonzero(positions < 0)
        present = len(old) if gone.size == 0 else int(gone[0])  # after a row gone, old dependencies prove nothing
        positions, dependent = positions[:present], dependent[:present]
        before = np.maximum.accumulate(np.concatenate([[-1], positions]))[:-1]  # latest new position of the rows before
        again = dependent & (positions > before)
        complete = gone.size == 0 and bool(np.all(again == dependent))
        return set(positions[again].tolist()), complete

    @property
    def echelon(self) -> BlockEchelonMod:
        """The reduced echelon form modulo p of the last basis chosen."""
        assert self._last is not None
        return self._last[2]

    def basis(self, labels: list[Encoded]) -> tuple[list[int], np.ndarray]:
        """Indices of the earliest rows independent of the rows before them, and their residues."""
        where = {x: i for i, x in enumerate(labels)}
        if self._last is not None:
            old, chosen_old, echelon = self._last
            known, complete = self._known(labels, where)
            if complete and all(where[x] < len(old) for x in old):
                # the previous basis again, then the new rows on its echelon form
                kept = sorted(where[x] for x in chosen_old)
                fresh = [] if echelon.size == self.n else echelon.absorb(self.memo.rows(labels[len(old) :]))
                chosen = kept + [len(old) + i for i in fresh]
                self._last = (labels, {labels[i] for i in chosen}, echelon)
                return chosen, self.memo.rows([labels[i] for i in chosen])
            candidates = [i for i in range(len(labels)) if i not in known]
        else:
            candidates = list(range(len(labels)))
        rows = self.memo.rows([labels[i] for i in candidates])
        echelon = BlockEchelonMod(self.n, self.p)
        local = echelon.absorb(rows)
        chosen = [candidates[i] for i in local]
        self._last = (labels, {labels[i] for i in chosen}, echelon)
        return chosen, rows[local]


class _ModularRound:
    """The residues modulo one small prime, memoised across rounds."""

    def __init__(self, model: POMDP, exact: ExactSteps, p: int) -> None:
        n = model.n_states
        self.p = p
        pairs = model.pairs
        inverses = np.array([pow(d, -1, p) for d in exact.step_dens], dtype=np.int64)  # one per step matrix
        # block i of beside holds T_i, block i of beside_t holds T_i^T, over their denominators
        beside = exact.forward.residues_beside(p, inverses)
        beside_t = exact.backward.residues_beside(p, inverses)
        start = sparse_residues(1, n, [(0, s, v) for s, v in enumerate(model.start) if v], p)[0]

        def product(rows: np.ndarray, beside: sparse.csr_matrix) -> np.ndarray:
            return sparse_mod_p(rows, beside, p)

        self.beliefs = Memo(start, beside, pairs, product, prepend=False)
        self.outcomes = Memo(np.ones(n, dtype=np.int64), beside_t, pairs, product, prepend=True)
        self.histories = _Choice(self.beliefs, n, p)
        self.tests = _Choice(self.outcomes, n, p)


class ExactADL:
    """Algorithm 1's rank rounds: modular choice, exact certificate, retried per prime."""

    def __init__(self, model: POMDP) -> None:
        self.model = model
        self.n = model.n_states
        self.entries: Entries = {pair: model.step_entries(*pair) for pair in model.pairs}
        self.exact = ExactSteps(model, self.entries)
        self.primes = [p for p in SMALL_PRIMES if all(d % p for d in self.exact.denominators)]
        complete = cached_basis(model)  # reused, never computed here
        self.true_rank = None if complete is None else complete.discovery.rank
        self._modular: dict[int, _ModularRound] = {}
        self._spans = {side: Spans(self.exact, side, self.n) for side in ("b", "u")}
        self._alive: dict[Encoded, bool] = {}
        self._supports = Memo(
            np.array([v != 0 for v in model.start]),
            self.exact.forward.pattern(),
            model.pairs,
            lambda rows, pattern: np.asarray((pattern.T @ rows.T.astype(np.int64)).T) > 0,
            prepend=False,
        )

    def possible(self, histories: Sequence[Encoded]) -> list[Encoded]:
        """The histories of nonzero probability (a nonempty belief support), in order."""
        alive = self._alive
        unseen = [h for h in histories if h not in alive]
        if unseen:
            alive.update(zip(unseen, np.any(self._supports.rows(unseen), axis=1).tolist()))
        return [h for h in histories if alive[h]]

    def rank_round(
        self,
        histories: list[Encoded],
        tests: list[Encoded],
        core_h: list[Encoded] | None,
        core_t: list[Encoded] | None,
    ) -> _Round:
        """The rank of D on ``histories`` x ``tests`` with its core histories and core tests,
        certified (the rank oracle of :func:`psrverify.psr.discovery.adl._run_adl`; the
        previous round's cores are None in round 1)."""
        for p in self.primes:
            if p not in self._modular:
                self._modular[p] = _ModularRound(self.model, self.exact, p)
            found = self._round(self._modular[p], histories, tests, core_h, core_t)
            if found is not None:
                return found
        raise DiscoveryError(f"could not certify an ADL round of task {self.model.name!r} with any prime")

    def _round(
        self,
        mod: _ModularRound,
        histories: list[Encoded],
        tests: list[Encoded],
        core_h: list[Encoded] | None,
        core_t: list[Encoded] | None,
    ) -> _Round | None:
        n, p, exact = self.n, mod.p, self.exact
        b_idx, b_rows = mod.histories.basis(histories)
        u_idx, u_rows = mod.tests.basis(tests)
        # A row of D is independent of the rows before it only if its belief is, so the
        # earliest independent rows of D are among the belief basis (chosen earliest first).
        # A basis of all n states is invertible: then every row of the other one is core.
        core_rows, core_cols = list(b_idx), list(u_idx)
        if len(b_idx) < n or len(u_idx) < n:
            small = matmul_mod_p(b_rows, u_rows.T.copy(), p)
            if len(u_idx) < n:
                core_rows = [b_idx[i] for i in BlockEchelonMod(len(u_idx), p).absorb(small)]
            if len(b_idx) < n:
                core_cols = [u_idx[j] for j in BlockEchelonMod(len(b_idx), p).absorb(np.ascontiguousarray(small.T))]
        rank = len(core_rows)  # a lower bound on the exact rank of D
        if len(core_cols) != rank:
            return None
        found = rank, [histories[i] for i in core_rows], [tests[j] for j in core_cols]
        # Upper bounds, cheapest first: rank D <= n; <= the rank of the whole system-dynamics
        # matrix, when complete discovery has certified it (D is a submatrix of it);
        # <= dim span B = |B basis| once certified; <= dim span U likewise; else the
        # exact rank of B_basis U_basis^T.  Only the spans the bound needs are proven.
        if rank == n or rank == self.true_rank:
            return found
        b_basis, u_basis = [histories[i] for i in b_idx], [tests[j] for j in u_idx]
        if rank == len(b_idx):
            return found if self._spans["b"].certify(histories, b_basis, core_h or [()], mod.histories.echelon) else None
        if rank == len(u_idx):
            return found if self._spans["u"].certify(tests, u_basis, core_t or [()], mod.tests.echelon) else None
        if not (self._spans["b"].certify(histories, b_basis, core_h or [()], mod.histories.echelon) and self._spans["u"].certify(tests, u_basis, core_t or [()], mod.tests.echelon)):
            return None
        b_exact = ExactMatrix.vstack([exact.belief(h) for h in b_basis], n).rep
        u_exact = ExactMatrix.vstack([exact.outcome(t)[0] for t in u_basis], n).rep
        if (b_exact * u_exact.transpose()).rank() != rank:
            return None  # the prime lost a dimension of D
        return found

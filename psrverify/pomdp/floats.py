"""The float64 mirror of an exact POMDP (:class:`FloatPOMDP`: each exact entry rounded once,
nothing else; built by :func:`psrverify.pomdp.model.float_mirror`) and the one simulation
core (its ``sample_start`` / ``sample_step(s)``)."""

from __future__ import annotations

from collections.abc import Sequence
from functools import cached_property
from typing import TYPE_CHECKING, Union, overload

import numpy as np

from psrverify import limits
from psrverify.errors import ModelError
from psrverify.pomdp.base import Encoded

if TYPE_CHECKING:  # pragma: no cover - scipy is imported where it is used (reading a spec must not load it)
    from scipy import sparse

__all__ = ["FloatPOMDP"]

FloatSteps = Union[np.ndarray, Sequence[Sequence["sparse.csr_matrix"]]]


class FloatPOMDP:
    """float64 mirror of a :class:`POMDP`: ``step(a, o)[s, s'] = P(s', o | s, a)``.

    Built with ``steps`` either a dense array ``[A, O, S, S]`` or, for large models,
    ``steps[a][o]`` ``scipy.sparse`` CSR matrices (:attr:`is_sparse`).  :attr:`steps`
    is always the dense array (built on demand for a sparse mirror: |A|·|O|·|S|²
    floats); :meth:`step` gives one matrix in the stored form.
    """

    def __init__(self, steps: FloatSteps, start: np.ndarray) -> None:
        from scipy import sparse

        self.start = np.asarray(start, dtype=np.float64)
        if isinstance(steps, np.ndarray):
            self._dense: np.ndarray | None = steps
            self._sparse: tuple[tuple[sparse.csr_matrix, ...], ...] | None = None
        else:
            self._dense = None
            self._sparse = tuple(tuple(sparse.csr_matrix(m) for m in per_o) for per_o in steps)

    @property
    def is_sparse(self) -> bool:
        return self._sparse is not None

    @property
    def n_states(self) -> int:
        return self.start.shape[0]

    @property
    def n_actions(self) -> int:
        return self._dense.shape[0] if self._dense is not None else len(self._sparse or ())

    @property
    def n_observations(self) -> int:
        if self._dense is not None:
            return self._dense.shape[1]
        return len(self._sparse[0]) if self._sparse else 0

    @property
    def steps(self) -> np.ndarray:
        """``steps[a, o, s, s']``, dense (for a sparse mirror built here once, refused beyond
        ``max_entries``)."""
        if self._dense is None:
            size = self.n_actions * self.n_observations * self.n_states**2
            limits.require("max_entries", size, f"a dense float step array ({size} entries)")
            assert self._sparse is not None
            self._dense = np.stack([np.stack([m.toarray() for m in per_o]) for per_o in self._sparse])
        return self._dense

    def step(self, action: int, observation: int) -> np.ndarray | sparse.csr_matrix:
        """``T_ao`` in the stored form: a dense array, or a CSR matrix for a sparse mirror."""
        if self._sparse is not None:
            return self._sparse[action][observation]
        assert self._dense is not None
        return self._dense[action, observation]

    def updated_belief(self, belief: np.ndarray, action: int, observation: int) -> np.ndarray:
        """Bayes' rule: ``b T_ao`` renormalised (the step in its stored form, dense or sparse), so
        the result is a distribution whatever the rounding; a step of float probability 0 (never
        possible, or underflowed) is a :class:`~psrverify.errors.ModelError`."""
        after = np.asarray(np.asarray(belief, dtype=np.float64) @ self.step(action, observation), dtype=np.float64).ravel()
        total = float(after.sum())
        if not total > 0.0:
            raise ModelError(f"step ({action}, {observation}) has float probability {total:.3g} from the belief")
        return after / total

    def advance(self, belief: np.ndarray, steps: Encoded) -> np.ndarray:
        vector = np.asarray(belief, dtype=np.float64)
        for a, o in steps:
            vector = vector @ self.step(a, o)
        return vector

    def probability(self, test: Encoded, history: Encoded = ()) -> float:
        after = self.advance(self.start, history)
        total = after.sum()
        if total <= 0:
            raise ModelError("history has probability 0 (float mirror)")
        return float(self.advance(after / total, test).sum())

    @cached_property
    def joint_cdf(self) -> np.ndarray:
        """Cumulative P(s', o | s, a) over the flattened (s', o) axis, per (a, s), dense
        (|A|·|S|²·|O| floats; the samplers of a sparse mirror use :attr:`_sparse_cdf`)."""
        joint = np.transpose(self.steps, (0, 2, 3, 1)).reshape(self.n_actions, self.n_states, -1)
        cdf = np.cumsum(joint, axis=2)
        cdf[:, :, -1] = 1.0  # guard against rounding: the last bin closes the row
        return cdf

    @cached_property
    def _sparse_cdf(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:attr:`joint_cdf` stored sparsely: row ``a·|S| + s`` holds the flat ``(s', o)``
        positions where the dense cdf rises, and its values there (the last position
        always present, closed to 1.0).  Sums run in the same order as the dense
        cumsum, and adding 0.0 changes nothing, so the values are bit-identical."""
        assert self._sparse is not None
        n_s, n_o = self.n_states, self.n_observations
        last = n_s * n_o - 1
        indptr = [0]
        positions: list[np.ndarray] = []
        values: list[np.ndarray] = []
        for a in range(self.n_actions):
            per_o = [m.tocsr() for m in self._sparse[a]]
            for s in range(n_s):
                flat_parts = []
                vals_parts = []
                for o, m in enumerate(per_o):
                    lo, hi = m.indptr[s], m.indptr[s + 1]
                    flat_parts.append(m.indices[lo:hi].astype(np.int64) * n_o + o)
                    vals_parts.append(m.data[lo:hi])
                flat = np.concatenate(flat_parts) if flat_parts else np.zeros(0, dtype=np.int64)
                vals = np.concatenate(vals_parts) if vals_parts else np.zeros(0)
                order = np.argsort(flat, kind="stable")
                flat, vals = flat[order], np.cumsum(vals[order])
                if flat.size and flat[-1] == last:
                    vals[-1] = 1.0
                else:
                    flat, vals = np.append(flat, last), np.append(vals, 1.0)
                positions.append(flat)
                values.append(vals)
                indptr.append(indptr[-1] + flat.size)
        return np.array(indptr, dtype=np.int64), np.concatenate(positions), np.concatenate(values)

    def _sparse_flat(self, action: int, state: int, u: float) -> int:
        indptr, positions, values = self._sparse_cdf
        row = action * self.n_states + state
        lo, hi = indptr[row], indptr[row + 1]
        j = int(np.searchsorted(values[lo:hi], u, side="right"))
        return int(positions[lo + min(j, hi - lo - 1)])

    @cached_property
    def start_cdf(self) -> np.ndarray:
        """Cumulative start distribution (scaled by its last entry when drawing)."""
        return np.cumsum(self.start)

    # ------------------------------------------------------------- simulation
    # The one simulation core: every simulator (simulate, the episode runners, the
    # belief-point explorer) draws starts and steps here, one uniform number per draw,
    # so the same seed gives the same trajectories everywhere.
    @overload
    def sample_start(self, rng: np.random.Generator, size: None = None) -> int: ...

    @overload
    def sample_start(self, rng: np.random.Generator, size: int) -> np.ndarray: ...

    def sample_start(self, rng: np.random.Generator, size: int | None = None) -> int | np.ndarray:
        """A start state (one ``rng.random()``), or ``size`` of them (``rng.random(size)``)."""
        cdf = self.start_cdf
        if size is None:
            return min(int(np.searchsorted(cdf, rng.random() * cdf[-1], side="right")), self.n_states - 1)
        draws = np.searchsorted(cdf, rng.random(size) * cdf[-1], side="right")
        return np.minimum(draws, self.n_states - 1).astype(np.int64)

    def sample_step(self, state: int, action: int, rng: np.random.Generator) -> tuple[int, int]:
        """``(s', o)`` drawn from P(s', o | s, a) with one ``rng.random()``."""
        if self._sparse is not None:
            flat = self._sparse_flat(action, state, rng.random())
        else:
            row = self.joint_cdf[action, state]
            flat = min(int(np.searchsorted(row, rng.random(), side="right")), row.shape[0] - 1)
        s2, o = divmod(flat, self.n_observations)
        return s2, o

    def sample_steps(
        self, states: np.ndarray, actions: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`sample_step` for ``N`` (state, action) pairs at once, with ``rng.random(N)``:
        next states and observations, ``[N]`` each (the same rule: a batch of one draws what
        one :meth:`sample_step` draws)."""
        states = np.asarray(states, dtype=np.int64)
        actions = np.asarray(actions, dtype=np.int64)
        u = rng.random(len(states))
        if self._sparse is not None:
            flat = np.array([self._sparse_flat(int(a), int(s), float(x)) for a, s, x in zip(actions, states, u)], dtype=np.int64)
            return np.divmod(flat, self.n_observations)
        rows = self.joint_cdf[actions, states]
        flat = np.minimum((rows <= u[:, None]).sum(axis=1), rows.shape[1] - 1)
        nxt, obs = np.divmod(flat, self.n_observations)
        return nxt, obs

"""PSRs learned from sampled trajectories: the spectral method and TPSR, on a Hankel matrix
estimated from data, so that the learned model can be verified against the true one exactly.

**Data.** ``episodes`` trajectories of ``length`` steps are sampled from the model under the
uniformly random policy (every choice from the Generator passed in). A word
``x = a_1 o_1 .. a_k o_k`` (``k <= length``) occurs as a prefix of a trajectory with probability
``|A|^-k f(x)``, ``f(x) = P(o_1..o_k | a_1..a_k)``, so ``f̂(x) = |A|^k count(x) / N`` is an
unbiased estimate (importance weighting by the policy's probabilities).

**Basis.** Histories ``H`` and tests ``T`` (each including the empty word): from data, the
words of length at most ``basis_length`` seen at least once, the most frequent first, at most
``max_basis`` of each (ties broken by the word's letters); or from exact discovery
(``basis="exact"``: the model's certified core histories and core tests), so that the error of
estimating the Hankel entries can be told apart from the error of a basis that misses the span.

**Spectral** (Hsu, Kakade and Zhang 2009; Balle, Carreras, Luque and Quattoni 2014, for
automata): ``Ĥ[h, t] = f̂(h t)``, ``Ĥ_σ[h, t] = f̂(h σ t)``; with ``V`` the top ``r`` right
singular vectors of ``Ĥ``: ``b_0 = Ĥ[ε, :] V``, ``b_∞ = (Ĥ V)^+ Ĥ[:, ε]``,
``B_σ = (Ĥ V)^+ Ĥ_σ V``, and ``f̃(x) = b_0 B_x1 .. B_xk b_∞``.

**TPSR** (Rosencrantz, Gordon and Thrun 2004; Boots, Siddiqi and Gordon 2010): the same
construction on ``P_{T,H}``, whose history side is the joint probability of the history under
the data's policy (not importance-corrected: ``P_{T,H}[t, h] = |A|^-|h| f(h t)``) and whose
test side is (``P(t^o | h, do t^a)``); ``U`` the top left singular vectors of ``P_{T,H}``,
``B_ao = U^T P_{T,ao,H} (U^T P_{T,H})^+``. The two estimators are consistent and differ at
finite ``N`` (the history weighting is a weighted least squares in the spectral form).

**Rank.** Given (``rank``), or the stated rule: the number of singular values of ``Ĥ`` above an
estimate of the noise's Frobenius norm, ``(sum of the entries' estimated variances)^(1/2)``
with ``var f̂(x) = |A|^(2|x|) p̂ (1 - p̂) / N``, ``p̂ = count(x) / N`` (Weyl: a singular value of
the true Hankel moves by at most the noise's spectral norm, at most its Frobenius norm); at
least 1.

The learned model is a float64 PSR in transformed coordinates: state ``b_h`` (a row),
``M[a, o] = B_ao`` and ``m[a, o] = B_ao b_∞`` (:class:`~psrverify.psr.model.FloatPSR`), with
``initial = b_0``: ``P(a o | h) = b_h · m_ao`` as for every PSR here.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from psrverify.errors import InvalidArgument, PsrVerifyError
from psrverify.pomdp import POMDP
from psrverify.psr.model import FloatPSR
from psrverify.validation import check_int, check_one_of

__all__ = [
    "METHODS",
    "BASES",
    "Samples",
    "Learned",
    "sample_trajectories",
    "learn_psr",
]

METHODS = ("spectral", "tpsr")
BASES = ("data", "exact")
#: Most histories and most tests of a basis from data.
MAX_BASIS = 200
Word = tuple[int, ...]


@dataclass(frozen=True)
class Samples:
    """``letters[i, t] = a · |O| + o`` of trajectory ``i`` at step ``t``."""

    letters: np.ndarray
    n_actions: int
    n_observations: int

    @property
    def episodes(self) -> int:
        return int(self.letters.shape[0])

    @property
    def length(self) -> int:
        return int(self.letters.shape[1])

    def prefix_counts(self, longest: int) -> Counter[Word]:
        """How many trajectories begin with each word of length ``<= longest`` (ε: all)."""
        counts: Counter[Word] = Counter({(): self.episodes})
        for k in range(1, min(longest, self.length) + 1):
            rows, n = np.unique(self.letters[:, :k], axis=0, return_counts=True)
            counts.update({tuple(int(x) for x in row): int(c) for row, c in zip(rows, n)})
        return counts


def sample_trajectories(model: POMDP, episodes: int, length: int, rng: np.random.Generator) -> Samples:
    """``episodes`` trajectories of ``length`` steps under the uniformly random policy."""
    check_int("episodes", episodes, min_value=1)
    check_int("length", length, min_value=1)
    fm = model.to_float()
    n_a, n_o = len(model.actions), len(model.observations)
    states = fm.sample_start(rng, episodes)
    letters = np.empty((episodes, length), dtype=np.int64)
    for t in range(length):
        actions = rng.integers(n_a, size=episodes)
        states, obs = fm.sample_steps(states, actions, rng)
        letters[:, t] = actions * n_o + obs
    return Samples(letters, n_a, n_o)


@dataclass(frozen=True)
class Learned:
    """A learned PSR and how it was learned: ``singular_values`` of the Hankel block (all of
    them), ``noise`` the rank rule's threshold, the basis sizes."""

    psr: FloatPSR
    actions: tuple[str, ...]
    observations: tuple[str, ...]
    method: str
    basis: str
    rank: int
    rank_rule: str
    singular_values: tuple[float, ...]
    noise: float
    histories: int
    tests: int
    episodes: int
    length: int


def _data_basis(counts: Counter[Word], basis_length: int, limit: int) -> list[Word]:
    words = [w for w in counts if 0 < len(w) <= basis_length]
    words.sort(key=lambda w: (-counts[w], len(w), w))
    return [()] + words[: limit - 1]


def _estimate(counts: Counter[Word], n: int, n_a: int, word: Word) -> tuple[float, float]:
    """f̂(word) and its estimated variance."""
    p = counts.get(word, 0) / n
    scale = float(n_a) ** len(word)
    return scale * p, scale * scale * p * (1 - p) / n


def _hankel(counts: Counter[Word], n: int, n_a: int, hs: Sequence[Word], ts: Sequence[Word], middle: Word = ()) -> tuple[np.ndarray, np.ndarray]:
    """``f̂(h middle t)`` over the basis, and each row's sum of the entries' variances."""
    out = np.empty((len(hs), len(ts)))
    var = np.zeros(len(hs))
    for i, h in enumerate(hs):
        for j, t in enumerate(ts):
            out[i, j], v = _estimate(counts, n, n_a, h + middle + t)
            var[i] += v
    return out, var


def _basis(model: POMDP, samples: Samples, counts: Counter[Word], basis: str, basis_length: int) -> tuple[list[Word], list[Word]]:
    if basis == "data":
        words = _data_basis(counts, basis_length, MAX_BASIS)
        return words, words
    from psrverify.psr.discovery.closure import discover

    found = discover(model)
    n_o = samples.n_observations

    def word(pairs: Sequence[tuple[int, int]]) -> Word:
        return tuple(a * n_o + o for a, o in pairs)

    hs = [()] + [word(h) for h in found.core_histories if h]
    ts = [()] + [word(t) for t in found.core_tests if t]
    return list(dict.fromkeys(hs)), list(dict.fromkeys(ts))


def learn_psr(
    model: POMDP,
    samples: Samples,
    *,
    method: str = "spectral",
    rank: int | None = None,
    basis: str = "data",
    basis_length: int = 2,
) -> Learned:
    """A PSR learned from ``samples`` of ``model`` (module docstring); ``model`` supplies only
    the names, and with ``basis="exact"`` its certified core tests and histories."""
    check_one_of("method", method, METHODS)
    check_one_of("basis", basis, BASES)
    check_int("basis_length", basis_length, min_value=1)
    if rank is not None:
        check_int("rank", rank, min_value=1)
    n, n_a, n_o = samples.episodes, samples.n_actions, samples.n_observations
    letters = n_a * n_o
    longest = 2 * basis_length + 1
    counts = samples.prefix_counts(samples.length)
    hs, ts = _basis(model, samples, counts, basis, basis_length)
    longest = max(len(h) for h in hs) + max(len(t) for t in ts) + 1
    if longest > samples.length:
        raise PsrVerifyError(
            f"the basis needs words of {longest} steps, the trajectories have {samples.length}: raise --length",
            where="--length",
        )
    big, var = _hankel(counts, n, n_a, hs, ts)
    weights = np.array([float(n_a) ** -len(h) for h in hs]) if method == "tpsr" else np.ones(len(hs))
    weighted = big * weights[:, None]
    _, sv, vt = np.linalg.svd(weighted, full_matrices=False)
    noise = float(np.sqrt(np.sum(var * weights**2)))
    rule = "given" if rank is not None else "singular values above the noise's Frobenius estimate"
    r = rank if rank is not None else max(1, int(np.count_nonzero(sv > noise)))
    if r > min(weighted.shape):
        raise InvalidArgument(f"rank {r} exceeds the Hankel block's {min(weighted.shape)}")
    v = vt[:r].T
    pinv = np.linalg.pinv(weighted @ v)
    b0 = big[0] @ v
    binf = pinv @ weighted[:, 0]
    M = np.empty((n_a, n_o, r, r))
    m = np.empty((n_a, n_o, r))
    for sigma in range(letters):
        block, _ = _hankel(counts, n, n_a, hs, ts, (sigma,))
        b = pinv @ (block * weights[:, None]) @ v
        M[sigma // n_o, sigma % n_o] = b
        m[sigma // n_o, sigma % n_o] = b @ binf
    psr = FloatPSR(name=f"{model.name}-{method}", M=M, m=m, initial=b0)
    return Learned(
        psr, model.actions, model.observations, method, basis, r, rule, tuple(float(x) for x in sv), noise, len(hs),
        len(ts), n, samples.length,
    )

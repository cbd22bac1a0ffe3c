"""CMAC tile coding over PSR prediction vectors and the action (paper sec. 4.2 and 5).

Every prediction-vector component lies in [0, 1] (it is a probability).  Each of
the ``tilings`` tilings cuts every component axis into cells of width
``step = 1 / levels``; tiling ``k`` is shifted by ``k * offset`` along *every*
axis (the paper's "8 overlapping hypercube tilings offset by 0.015625": a
diagonal displacement, not the asymmetric one of Sutton's ``tiles3``).  The
action axis is cut into ``|A|`` segments, so each action has tiles of its own.
A query ``(p, a)`` activates exactly one tile per tiling.

Tile ``(k, a, c_1..c_d)`` has integer coordinates computed as ``tiles3`` does:
each component (first clipped to [0, 1]: float PSR updates can stray by an
ulp) is quantised once at the offset's resolution, ``u_j = floor(p_j * levels * s)``,
and ``c_j = (u_j + k) // s`` where ``s = step / offset`` must be a whole number
(paper: s = 8).  That is ``floor((p_j + k * offset) / step)`` without a
rounding per tiling.  A dense table would hold ``levels**d`` tiles per
tiling, so tiles get slots in a sparse, insertion-ordered table instead:

* A tile's *key* is an int64 computed from its coordinates by fixed integer
  arithmetic: the exact mixed-radix number ``((k*|A| + a) * R + c_1) * R + ...``
  when that fits in 62 bits (8 core tests, 8 levels, 8 tilings, 4 actions: it
  does), otherwise a splitmix64 mix of the coordinates (then two distinct tiles
  share a key with probability about ``n**2 / 2**64`` for ``n`` tiles seen).
  Python's ``hash()`` is never used, so keys are the same in every process.
* The first ``memory`` distinct keys get slots ``0, 1, 2, ...`` in order of
  first appearance (row-major over queries, then tilings).  Same queries in the
  same order give the same slots, across runs and processes.
* **Memory full** (the ``tiles3`` rule): once ``memory`` tiles are stored, a
  new key is not stored; it is folded into the table at slot
  ``splitmix64(key) % memory``, sharing that slot's weight with whatever tile
  owns it.  :attr:`TileCoder.collisions` counts the lookups answered this way
  (every lookup, not distinct tiles, as ``tiles3``'s overfull count does).

Looking a tile up allocates its slot (as in ``tiles3``); there is no read-only
mode, since an unseen tile's weight is just the next random initial weight.

Speed (``benchmarks/bench_tiles.py``): keys come from a weighted histogram of
the remainders ``u_j mod s`` and one small matrix product (no ``[N, r, d]``
array); the table is a sorted key array searched with sorted queries after one
stable sort of ``key << b | position``.  About 20x a per-tile Python loop on
10,000 queries of 8-dimensional states.
"""

from __future__ import annotations

import numpy as np

from psrverify.errors import InvalidArgument
from psrverify.validation import check_float, check_int

__all__ = ["TileCoder", "splitmix64"]

_EXACT_LIMIT = 1 << 62
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)


def splitmix64(values: np.ndarray) -> np.ndarray:
    """The splitmix64 finaliser on a uint64 array (wrapping arithmetic, no Python hash).

    >>> int(splitmix64(np.array([0], dtype=np.uint64))[0])
    16294208416658607535
    """
    z = np.asarray(values, dtype=np.uint64) + _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


def _offsets_per_step(step: float, offset: float) -> int:
    """How many tiling offsets fit in the tile width ``step``: a whole number, or an error."""
    check_float("offset", offset, min_value=0, exclude_min=True)
    ratio = step / offset
    per_step = round(ratio)
    if per_step < 1 or abs(ratio - per_step) > 1e-9 * ratio:
        near = step / max(per_step, 1)
        raise InvalidArgument(
            f"offset must divide the tile width {step:g} a whole number of times, "
            f"got {offset!r} (width/offset = {ratio:.6g}); did you mean {near:.6g}?"
        )
    return per_step


class TileCoder:
    """CMAC tile coder: ``indices(states, actions)`` gives the ``tilings`` active slots.

    (Longer than a screen: the vectorised coder, its hashed memory and its collision counts
    are one object; each method is short.)

    Args:
        dims: length of the prediction vector (the number of core tests).
        n_actions: |A|; the action picks its own segment of the action axis.
        tilings: r, the number of overlapping tilings (paper: 8).
        levels: cells per component axis; ``None`` means ``dims`` (step 1/|Q|, paper: 0.125 for 8).
        offset: shift between successive tilings; ``None`` means ``step / tilings``
            (paper: 0.015625).
        memory: at most this many tiles are stored (see the module docstring for what
            happens when it is full).
    """

    def __init__(
        self,
        dims: int,
        n_actions: int,
        *,
        tilings: int = 8,
        levels: int | None = None,
        offset: float | None = None,
        memory: int = 1 << 20,
    ) -> None:
        self.dims = check_int("dims", dims, min_value=1)
        self.n_actions = check_int("n_actions", n_actions, min_value=1)
        self.tilings = check_int("tilings", tilings, min_value=1)
        self.levels = self.dims if levels is None else check_int("levels", levels, min_value=1)
        self.memory = check_int("memory", memory, min_value=1)
        self.step = 1.0 / self.levels
        per_step = _offsets_per_step(self.step, self.step / self.tilings if offset is None else offset)
        #: Offsets per tile width: a component is quantised once to u = floor(x / offset).
        self._per_step = per_step
        self._shift = per_step.bit_length() - 1 if per_step & (per_step - 1) == 0 else None
        self.offset = self.step / per_step
        self._tiling_index = np.arange(self.tilings, dtype=np.int64)
        # Largest coordinate any tiling can produce, for the mixed radix.
        radix = (self.levels * per_step + self.tilings - 1) // per_step + 1
        self.radix = radix
        total = self.tilings * self.n_actions * radix**self.dims
        #: Whether keys are exact mixed-radix numbers (True) or splitmix64 mixes (False).
        self.exact_keys = total <= _EXACT_LIMIT
        self._key_bits = int(total - 1).bit_length()
        # F[v, k] = floor((v + k) / s): how far tiling k moves a remainder v.
        self._step_ups = np.floor(
            (np.arange(per_step)[:, None] + self._tiling_index[None, :]) / per_step
        ).astype(np.float64)
        # Coordinate sums (and every partial sum) stay below R**d; below 2**53
        # keys() may use exact float products.
        self._float_sums = radix**self.dims < 1 << 53
        if self.exact_keys:
            self._exact_key_tables()
        self._keys = np.empty(0, dtype=np.int64)  # sorted stored keys
        self._slots = np.empty(0, dtype=np.int64)  # slot of each sorted key
        self.collisions = 0

    def _exact_key_tables(self) -> None:
        """The place values of exact mixed-radix keys (``exact_keys``)."""
        radix = self.radix
        self._powers = np.array([radix ** (self.dims - 1 - j) for j in range(self.dims)], dtype=np.int64)
        self._powers_float = self._powers.astype(np.float64)
        block = radix**self.dims
        # _prefix[a, k] = (k * |A| + a) * R**d, gathered by action into [N, tilings].
        self._prefix = np.ascontiguousarray(
            (np.arange(self.tilings * self.n_actions, dtype=np.int64) * block)
            .reshape(self.tilings, self.n_actions)
            .T
        )

    @property
    def size(self) -> int:
        """Number of tiles stored so far (at most ``memory``)."""
        return int(self._keys.shape[0])

    def _clipped(self, states: np.ndarray) -> np.ndarray:
        x = np.asarray(states, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.dims:
            raise InvalidArgument(f"states must have shape [N, {self.dims}], got {x.shape}")
        if not np.isfinite(x).all():
            raise InvalidArgument("states contain NaN or infinite components")
        return np.clip(x, 0.0, 1.0)

    def coordinates(self, states: np.ndarray) -> np.ndarray:
        """Integer tile coordinates ``[N, tilings, dims]`` of each state in each tiling."""
        x = self._clipped(states)
        quantised = np.floor(x * (self.levels * self._per_step)).astype(np.int64)
        shifted = quantised[:, None, :] + self._tiling_index[None, :, None]
        if self._shift is not None:  # a power of two (the paper's 8): a shift is cheaper
            return shifted >> self._shift
        return shifted // self._per_step

    def keys(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """The int64 key ``[N, tilings]`` of every active tile (see the module docstring)."""
        acts = np.asarray(actions, dtype=np.int64).reshape(-1)
        x = self._clipped(states)
        if acts.shape[0] != x.shape[0]:
            raise InvalidArgument(f"{acts.shape[0]} actions for {x.shape[0]} states")
        if acts.size and (acts.min() < 0 or acts.max() >= self.n_actions):
            raise InvalidArgument(f"actions must lie in 0..{self.n_actions - 1}, got {acts.min()}..{acts.max()}")
        if self.exact_keys and self._float_sums:
            return self._prefix[acts] + self._coordinate_sums(x)
        coords = self.coordinates(x)
        if self.exact_keys:
            return self._prefix[acts] + coords @ self._powers
        tiling = np.arange(self.tilings, dtype=np.uint64)[None, :]
        h = splitmix64(tiling * np.uint64(self.n_actions) + acts.astype(np.uint64)[:, None])
        for j in range(self.dims):
            h = splitmix64(h ^ coords[:, :, j].astype(np.uint64))
        return (h >> np.uint64(1)).astype(np.int64)

    def _coordinate_sums(self, x: np.ndarray) -> np.ndarray:
        """``Σ_j c_kj R^(d-1-j)`` as ``[N, tilings]`` without forming the coordinates.

        With ``u = q s + m`` (``0 <= m < s``), ``c_kj = q_j + floor((m_j + k) / s)``, so
        the sum is ``q · P + W F`` where ``W[n, v] = Σ_{j: m_j = v} P_j`` (a weighted
        histogram of the remainders) and ``F[v, k] = floor((v + k) / s)`` is a small
        constant matrix.  Every value is an integer below 2**53: float64 is exact.
        """
        s = self._per_step
        n = x.shape[0]
        u = np.floor(x * (self.levels * s))
        q = np.floor(u / s)
        m = (u - q * s).astype(np.int64)
        bins = (np.arange(n, dtype=np.int64)[:, None] * s + m).reshape(-1)
        weights = np.broadcast_to(self._powers_float, (n, self.dims)).reshape(-1)
        histogram = np.bincount(bins, weights=weights, minlength=n * s).reshape(n, s)
        sums = (q @ self._powers_float)[:, None] + histogram @ self._step_ups
        return sums.astype(np.int64)

    def indices(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Slots ``[N, tilings]`` (int64) of the tiles that ``(states[i], actions[i])`` activates.

        New tiles are stored in order of first appearance; once ``memory`` tiles
        are stored, new ones are folded by hashing (:attr:`collisions` counts them).
        """
        keys = self.keys(states, actions)
        return self._lookup(keys.reshape(-1)).reshape(keys.shape)

    def _merge(self, where: np.ndarray, keys: np.ndarray, slots: np.ndarray) -> None:
        """Insert sorted ``keys`` at the sorted insertion points ``where`` (one pass, no np.insert)."""
        if not self._keys.shape[0]:
            self._keys, self._slots = keys, slots
            return
        total = self._keys.shape[0] + keys.shape[0]
        placed = where + np.arange(keys.shape[0])
        old = np.ones(total, dtype=bool)
        old[placed] = False
        merged_keys = np.empty(total, dtype=np.int64)
        merged_slots = np.empty(total, dtype=np.int64)
        merged_keys[placed], merged_slots[placed] = keys, slots
        merged_keys[old], merged_slots[old] = self._keys, self._slots
        self._keys, self._slots = merged_keys, merged_slots

    def _stable_order(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(order, keys[order])`` for a stable sort of the keys.

        Packing ``key << b | position`` into one int64 and sorting the values
        is stable (positions are distinct) and about 2.5x faster than
        ``argsort`` (numpy's SIMD sort); hashed keys are too wide to pack.
        """
        bits = max(int(keys.shape[0] - 1).bit_length(), 1)
        if self.exact_keys and self._key_bits + bits <= 63:
            packed = np.sort((keys << bits) | np.arange(keys.shape[0], dtype=np.int64))
            return packed & ((1 << bits) - 1), packed >> bits
        order = np.argsort(keys, kind="stable")
        return order, keys[order]

    def _lookup(self, keys: np.ndarray) -> np.ndarray:
        # Work on the keys in sorted order: searchsorted with sorted queries is
        # cache-friendly (about 8x faster than random-order queries on 80,000 keys).
        order, ordered = self._stable_order(keys)
        stored = self._keys
        n = stored.shape[0]
        pos = np.searchsorted(stored, ordered)
        if n:
            found = stored[np.minimum(pos, n - 1)] == ordered
        else:
            found = np.zeros(ordered.shape[0], dtype=bool)
        if found.all():  # a warm table: every tile is stored
            slots = np.empty(keys.shape[0], dtype=np.int64)
            slots[order] = self._slots[pos]
            return slots
        slots_ordered = np.empty(ordered.shape[0], dtype=np.int64)
        slots_ordered[found] = self._slots[pos[found]]
        if found.any():
            missing = ~found
            missing_keys, missing_order, missing_pos = ordered[missing], order[missing], pos[missing]
        else:  # a fresh table or a batch of new tiles: skip the masking
            missing = slice(None)
            missing_keys, missing_order, missing_pos = ordered, order, pos
        is_start = np.empty(missing_keys.shape[0], dtype=bool)
        is_start[0] = True
        np.not_equal(missing_keys[1:], missing_keys[:-1], out=is_start[1:])
        starts = np.flatnonzero(is_start)
        run = np.cumsum(is_start) - 1  # which new key each missing lookup is
        unique = missing_keys[starts]  # sorted, distinct
        first = missing_order[starts]  # first appearance of each (the sort is stable)
        # Rank of each new key by first appearance, by counting instead of sorting.
        seen = np.zeros(keys.shape[0], dtype=np.int64)
        seen[first] = 1
        rank = np.cumsum(seen)[first] - 1
        kept = rank < self.memory - n
        new_slots = n + rank
        if not kept.all():
            folded = ~kept
            new_slots[folded] = (
                splitmix64(unique[folded].astype(np.uint64)) % np.uint64(self.memory)
            ).astype(np.int64)
            self.collisions += int(folded[run].sum())
        slots_ordered[missing] = new_slots[run]
        if kept.any():
            self._merge(missing_pos[starts][kept], unique[kept], new_slots[kept])
        slots = np.empty(keys.shape[0], dtype=np.int64)
        slots[order] = slots_ordered
        return slots

"""CMAC tile coder: r active tiles, sharing by distance and action, determinism, memory-full rule."""

from __future__ import annotations

import hashlib
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from psrverify.errors import InvalidArgument
from psrverify.planning.qlearning import QLearningParams
from psrverify.planning.tiles import TileCoder

ROOT = Path(__file__).resolve().parents[2]


def shared(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Tiles two index rows have in common, per row."""
    return np.array([len(set(x) & set(y)) for x, y in zip(a.tolist(), b.tolist())])


def reference_tile(coder: TileCoder, state: np.ndarray, action: int, k: int) -> tuple[int, ...]:
    """Tile of tiling k computed one coordinate at a time (floor((x + k*offset) / step))."""
    return (k, action) + tuple(
        math.floor((min(max(float(x), 0.0), 1.0) + k * coder.offset) / coder.step) for x in state
    )


def test_paper_settings_for_eight_core_tests() -> None:
    params = QLearningParams()
    coder = TileCoder(8, 4, tilings=params.tilings, levels=params.levels, offset=params.offset, memory=params.memory)
    assert (coder.tilings, coder.levels, coder.step, coder.offset) == (8, 8, 0.125, 0.015625)
    assert coder.exact_keys


@pytest.mark.parametrize("dims", [1, 3, 8, 20])
def test_every_query_activates_exactly_r_distinct_tiles(dims: int) -> None:
    coder = TileCoder(dims, 4)
    rng = np.random.default_rng(1)
    idx = coder.indices(rng.random((500, dims)), rng.integers(4, size=500))
    assert idx.shape == (500, 8) and idx.dtype == np.int64
    assert all(len(set(row)) == 8 for row in idx.tolist())
    assert coder.exact_keys == (dims <= 8)


@pytest.mark.parametrize(
    ("dims", "tilings", "levels", "offset"),
    [
        (3, 4, 3, None),  # exact keys, float coordinate sums
        (3, 3, 3, None),  # offsets that are not a power of two per step
        (3, 8, 3, 1 / 48),  # offset step / (2 * tilings)
        (2, 4, 3, 1 / 3),  # offset a whole step: coordinates step up every tiling
        (10, 8, 40, None),  # exact keys too wide for float sums: integer coordinates
        (20, 4, 20, None),  # hashed keys
    ],
)
def test_same_slot_exactly_when_same_reference_tile(
    dims: int, tilings: int, levels: int, offset: float | None
) -> None:
    # Catches a key map that merges distinct tiles or splits one tile, on every key path.
    coder = TileCoder(dims, 2, tilings=tilings, levels=levels, offset=offset)
    assert coder.exact_keys == (dims < 20)
    rng = np.random.default_rng(2)
    base = rng.random((40, dims))
    near = base.copy()  # each near point moves in one component by up to half a step
    dim = rng.integers(dims, size=40)
    near[np.arange(40), dim] = np.clip(base[np.arange(40), dim] + rng.uniform(-0.5, 0.5, 40) * coder.step, 0, 1)
    states = np.vstack([base, near])
    base_actions = rng.integers(2, size=40)
    actions = np.concatenate([base_actions, base_actions])
    idx = coder.indices(states, actions)
    slot_of: dict[tuple[int, ...], int] = {}
    for i in range(states.shape[0]):
        for k in range(coder.tilings):
            tile = reference_tile(coder, states[i], int(actions[i]), k)
            assert slot_of.setdefault(tile, int(idx[i, k])) == idx[i, k]
    assert len(set(slot_of.values())) == len(slot_of) == coder.size
    assert coder.size < idx.size  # some tiles were shared, so merging was exercised


def test_points_closer_than_the_offset_in_one_component_share_r_minus_1() -> None:
    coder = TileCoder(8, 4)
    rng = np.random.default_rng(3)
    n = 2000
    a = rng.random((n, 8))
    b = a.copy()
    dim = rng.integers(8, size=n)
    b[np.arange(n), dim] = np.clip(a[np.arange(n), dim] + rng.uniform(-1, 1, n) * coder.offset * 0.999, 0, 1)
    acts = rng.integers(4, size=n)
    common = shared(coder.indices(a, acts), coder.indices(b, acts))
    assert common.min() >= coder.tilings - 1
    assert (common == coder.tilings - 1).any()  # the bound is reached, so the test has teeth


def test_points_closer_than_the_offset_everywhere_share_r_minus_dims() -> None:
    # With the paper's diagonal offsets each component can cross one tiling's edge.
    coder = TileCoder(3, 2, tilings=8, levels=4)
    rng = np.random.default_rng(4)
    a = rng.random((2000, 3))
    b = np.clip(a + rng.uniform(-1, 1, a.shape) * coder.offset * 0.999, 0, 1)
    acts = rng.integers(2, size=2000)
    common = shared(coder.indices(a, acts), coder.indices(b, acts))
    assert common.min() >= coder.tilings - 3


def test_points_more_than_a_step_apart_in_one_component_share_nothing() -> None:
    coder = TileCoder(8, 4)
    rng = np.random.default_rng(5)
    n = 2000
    a = rng.random((n, 8)) * 0.4
    b = a.copy()
    dim = rng.integers(8, size=n)
    b[np.arange(n), dim] += coder.step * rng.uniform(1.001, 4.0, n)
    b = np.clip(b, 0, 1)
    far = np.abs(b - a).max(axis=1) > coder.step
    acts = rng.integers(4, size=n)
    common = shared(coder.indices(a[far], acts[far]), coder.indices(b[far], acts[far]))
    assert far.sum() > n // 2 and common.max() == 0


def test_same_point_different_actions_share_nothing() -> None:
    coder = TileCoder(8, 4)
    rng = np.random.default_rng(6)
    states = rng.random((300, 8))
    per_action = [coder.indices(states, np.full(300, a)) for a in range(4)]
    for a in range(4):
        for b in range(a + 1, 4):
            assert shared(per_action[a], per_action[b]).max() == 0
    assert shared(per_action[0], coder.indices(states, np.zeros(300, dtype=int))).min() == 8


def test_components_outside_unit_interval_are_clipped() -> None:
    coder = TileCoder(2, 1)
    raw = np.array([[-1e-12, 1.0 + 1e-12], [0.3, 0.7]])
    assert np.array_equal(coder.indices(raw, [0, 0]), coder.indices(np.clip(raw, 0, 1), [0, 0]))


def test_slots_follow_first_appearance_and_are_stable() -> None:
    coder = TileCoder(2, 2, tilings=2, levels=2)
    first = coder.indices(np.array([[0.1, 0.1]]), [0])
    assert first.tolist() == [[0, 1]]
    assert coder.indices(np.array([[0.9, 0.9], [0.1, 0.1]]), [1, 0]).tolist() == [[2, 3], [0, 1]]
    assert coder.size == 4


def test_memory_full_folds_new_tiles_and_counts_collisions() -> None:
    coder = TileCoder(4, 2, tilings=4, memory=10)
    rng = np.random.default_rng(7)
    states, actions = rng.random((50, 4)), rng.integers(2, size=50)
    keys = coder.keys(states, actions).reshape(-1).tolist()
    stored = list(dict.fromkeys(keys))[:10]  # the first ten distinct tiles, in order of appearance
    idx = coder.indices(states, actions).reshape(-1)
    assert coder.size == 10
    assert idx.min() >= 0 and idx.max() < 10
    for slot, key in enumerate(stored):
        assert set(idx[[k == key for k in keys]].tolist()) == {slot}
    folded = sum(k not in stored for k in keys)
    assert folded > 0 and coder.collisions == folded
    assert np.array_equal(coder.indices(states, actions).reshape(-1), idx)  # folding is deterministic
    assert coder.collisions == 2 * folded and coder.size == 10


def _digest(dims: int, seed: int) -> str:
    """Slots and keys of a workload that revisits tiles (a few centres, small jitter)."""
    coder = TileCoder(dims, 4)
    rng = np.random.default_rng(seed)
    centres = rng.random((20, dims))
    states = np.clip(centres[rng.integers(20, size=3000)] + rng.normal(0, 0.01, (3000, dims)), 0, 1)
    actions = rng.integers(4, size=3000)
    idx = coder.indices(states, actions)
    assert coder.size < idx.size  # tiles are revisited, so slots depend on the data
    return hashlib.sha256(idx.tobytes() + coder.keys(states, actions).tobytes()).hexdigest()


@pytest.mark.parametrize("dims", [8, 20])
def test_indices_identical_in_another_process(dims: int) -> None:
    code = (
        "import sys; sys.path.insert(0, 'tests/unit'); "
        f"from test_tiles import _digest; print(_digest({dims}, 11))"
    )
    env = dict(os.environ, PYTHONHASHSEED="12345", PYTHONPATH=str(ROOT))
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == _digest(dims, 11)
    assert _digest(dims, 11) != _digest(dims, 12)


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"dims": 0, "n_actions": 4}, "dims"),
        ({"dims": 2, "n_actions": 4, "tilings": 0}, "tilings"),
        ({"dims": 2, "n_actions": 4, "offset": -0.1}, "offset"),
        ({"dims": 2, "n_actions": 4, "memory": 0}, "memory"),
        ({"dims": 2, "n_actions": 4, "offset": 0.2}, "did you mean 0.25"),
    ],
)
def test_bad_arguments_name_the_argument(kwargs: dict, word: str) -> None:
    with pytest.raises(InvalidArgument, match=word):
        TileCoder(**kwargs)


def test_bad_queries_are_rejected() -> None:
    coder = TileCoder(2, 2)
    with pytest.raises(InvalidArgument, match="shape"):
        coder.indices(np.zeros((3, 5)), [0, 0, 0])
    with pytest.raises(InvalidArgument, match="actions"):
        coder.indices(np.zeros((1, 2)), [2])
    with pytest.raises(InvalidArgument, match="NaN"):
        coder.indices(np.array([[0.5, np.nan]]), [0])

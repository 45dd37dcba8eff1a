"""Grid cells, packed keys and the exact key index, against plain Python."""

from __future__ import annotations


import numpy as np
import pytest

from atc_env.grid import (
    EMPTY_KEY,
    KEY_OFFSET,
    Grid,
    KeyIndex,
    lookup_rows,
    pack_cell,
    pack_cells,
    unpack_keys,
    wrap_angle,
)

LIMIT = KEY_OFFSET - 1


def random_cells(rng: np.random.Generator, n: int) -> np.ndarray:
    return rng.integers(-LIMIT, LIMIT + 1, (n, 4))


def test_pack_unpack_round_trip_and_numba_pack_agrees():
    rng = np.random.default_rng(0)
    cells = random_cells(rng, 200_000)
    cells[:8] = [
        [LIMIT] * 4,
        [-LIMIT] * 4,
        [0] * 4,
        [-1] * 4,
        [LIMIT, -LIMIT, 0, -1],
        [-1, 0, 0, 0],
        [0, -1, -1, -1],
        [1, 2, 3, 4],
    ]
    keys = pack_cells(cells)
    np.testing.assert_array_equal(unpack_keys(keys), cells)
    assert len(np.unique(keys)) == len(np.unique(cells, axis=0))  # distinct cells, distinct keys
    assert not np.any(keys == EMPTY_KEY)
    for c, k in zip(cells[:2000], keys[:2000]):
        assert pack_cell(*c) == k


def test_pack_rejects_cells_out_of_range():
    with pytest.raises(ValueError, match="cell index"):
        pack_cells(np.array([0, 0, KEY_OFFSET, 0]))
    with pytest.raises(ValueError, match="cell index"):
        pack_cells(np.array([-KEY_OFFSET, 0, 0, 0]))


def test_key_index_matches_a_python_dict():
    rng = np.random.default_rng(1)
    index = KeyIndex(capacity=16)  # forces many doublings
    reference: dict[int, int] = {}
    for _ in range(40):
        # batches with repeats inside and across batches, from a small pool so they collide
        batch = pack_cells(rng.integers(-40, 40, (rng.integers(1, 3000), 4)))
        rows = index.add(batch)
        for k, r in zip(batch.tolist(), rows.tolist()):
            assert reference.setdefault(k, len(reference)) == r
    assert len(index) == len(reference)
    np.testing.assert_array_equal(index.keys, np.array(list(reference), dtype=np.int64))
    probe = pack_cells(rng.integers(-45, 45, (50_000, 4)))
    expected = np.array([reference.get(k, -1) for k in probe.tolist()])
    np.testing.assert_array_equal(index.find(probe), expected)
    np.testing.assert_array_equal(lookup_rows(index.table_keys, index.table_rows, probe), expected)
    assert np.count_nonzero(expected == -1) > 0 and np.count_nonzero(expected >= 0) > 0


def test_key_index_grows_by_doubling_and_keeps_its_table_half_full():
    """Adding a few keys to many costs those keys: the row keys are stored with room to spare
    (a few reallocations in all, not one per add) and the table stays at most half full, sized
    by the keys really added (not by repeats or keys already seen)."""
    rng = np.random.default_rng(4)
    index = KeyIndex(capacity=16)
    moves, last = 0, None
    seen = pack_cells(rng.integers(-60, 60, (200, 4)))
    for _ in range(300):
        batch = np.concatenate(
            [rng.choice(seen, 5_000), pack_cells(rng.integers(-60, 60, (40, 4)))]
        )  # mostly seen
        index.add(batch)
        moves, last = moves + (index._keys is not last), index._keys
        assert (
            2 * len(index) <= index.table_keys.shape[0] < 4 * (len(index) + 40)
        )  # 40: the new keys of a batch
        assert np.count_nonzero(index.table_keys != EMPTY_KEY) == len(index)
    assert len(index) > 10_000 and moves <= 12  # ~log2(n) reallocations
    np.testing.assert_array_equal(index.find(index.keys), np.arange(len(index)))
    with pytest.raises(ValueError, match="read-only"):
        index.keys[0] = 7  # a view of the index's own storage


def test_key_index_with_wide_random_keys_and_from_keys():
    rng = np.random.default_rng(2)
    keys = np.unique(pack_cells(random_cells(rng, 100_000)))
    rng.shuffle(keys)
    index = KeyIndex.from_keys(keys)
    np.testing.assert_array_equal(index.find(keys), np.arange(len(keys)))
    np.testing.assert_array_equal(index.keys, keys)
    assert index.table_keys.shape[0] >= 2 * len(keys)  # at most half full
    with pytest.raises(ValueError, match="unique"):
        KeyIndex.from_keys(np.array([5, 7, 5]))
    with pytest.raises(ValueError, match="EMPTY_KEY"):
        KeyIndex().add(np.array([EMPTY_KEY]))
    assert KeyIndex().find(keys[:10]).tolist() == [-1] * 10


def test_grid_cell_and_center_round_trip():
    grid = Grid((125.0, 125.0, 50.0, 0.05))
    rng = np.random.default_rng(3)
    states = np.column_stack(
        [
            rng.uniform(-2e5, 2e5, (20_000, 2)),
            rng.uniform(-500, 15_000, 20_000),
            rng.uniform(-10, 10, 20_000),
        ]
    )
    cells = grid.cell(states)
    # floor(s / rho) per axis, bearing wrapped first (paper eq. 5)
    expected = np.floor(
        np.column_stack([states[:, :3], wrap_angle(states[:, 3])]) / grid.rho
    ).astype(np.int64)
    np.testing.assert_array_equal(cells, expected)
    centres = grid.center(cells)
    np.testing.assert_array_equal(grid.cell(centres), cells)
    err = np.abs(states[:, :3] - centres[:, :3])
    assert np.all(err <= grid.rho[:3] / 2 + 1e-9)
    np.testing.assert_array_equal(grid.key(states), pack_cells(cells))
    # the bearing cells cover [-pi, pi): -63 .. 62 at 0.05 rad
    assert cells[:, 3].min() == -63 and cells[:, 3].max() == 62

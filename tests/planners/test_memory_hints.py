"""planners.search.memory_hints: hints that must not change what a kernel computes."""

from __future__ import annotations

import re

import numba
import numpy as np
import pytest

from planners.search.memory_hints import borrowed, prefetch_row


@numba.njit
def _gather(table, rows, ahead):
    """Sum of table[rows[i], 0], prefetching `ahead` rows in advance (0: no prefetch)."""
    total = 0.0
    for i in range(rows.shape[0]):
        if ahead > 0 and i + ahead < rows.shape[0]:
            prefetch_row(table, rows[i + ahead])
        total += table[rows[i], 0]
    return total


@numba.njit
def _gather_column(column, rows):
    """The same for a strided 1-D view, prefetching 8 rows ahead."""
    total = 0.0
    for i in range(rows.shape[0]):
        if i + 8 < rows.shape[0]:
            prefetch_row(column, rows[i + 8])
        total += column[rows[i]]
    return total


@numba.njit
def _prefetch_anywhere(table, rows):
    for i in range(rows.shape[0]):
        prefetch_row(table, rows[i])
    return table.shape[0]


@numba.njit
def _scale_in_place(values, factor):
    for i in range(values.shape[0]):
        values[i] *= factor


@numba.njit
def _scale_borrowed(values, factor):
    _scale_in_place(borrowed(values), factor)
    return borrowed(values).sum()


def test_prefetch_changes_no_result_on_any_layout():
    rng = np.random.default_rng(0)
    table = rng.normal(size=(1 << 14, 2))
    rows = rng.integers(0, table.shape[0], 5_000)
    expected = table[rows, 0].sum()  # numpy, in the same order of addition as the kernel
    for ahead in (0, 1, 8):
        assert _gather(table, rows, ahead) == pytest.approx(expected, rel=1e-12)
    column = table[:, 1]  # a strided 1-D view, as the weight table's key column (cell_keys)
    assert _gather_column(column, rows) == pytest.approx(table[rows, 1].sum(), rel=1e-12)
    # and the hint is really there: a read prefetch, kept in every cache level, of data
    for kernel in (_gather, _gather_column):
        llvm = kernel.inspect_llvm(kernel.signatures[0])
        assert re.search(
            r"call void @llvm\.prefetch\.p0\(ptr [^,]+, i32 0, i32 3, i32 1\)", llvm
        ), kernel


def test_prefetch_out_of_range_is_only_a_wasted_hint():
    """llvm.prefetch never faults: far outside the array, even at negative rows."""
    table = np.zeros((16, 2))
    far = np.array([16, 1 << 20, 1 << 40, -1, -(1 << 30)], dtype=np.int64)
    assert _prefetch_anywhere(table, far) == 16


def test_borrowed_view_is_the_same_memory():
    values = np.arange(1.0, 101.0)
    total = _scale_borrowed(values, 2.0)
    np.testing.assert_array_equal(values, 2.0 * np.arange(1.0, 101.0))  # writes reach the owner
    assert total == pytest.approx(values.sum())


def test_hints_reject_what_is_not_an_array():
    @numba.njit
    def prefetch_a_number(x):
        prefetch_row(x, 0)

    @numba.njit
    def borrow_a_number(x):
        return borrowed(x)

    with pytest.raises(numba.core.errors.TypingError):
        prefetch_a_number(1.0)
    with pytest.raises(numba.core.errors.TypingError):
        borrow_a_number(1.0)

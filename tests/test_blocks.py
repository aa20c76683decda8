"""`blocks`: every row of every slice is visited once, with one or several threads, and a worker's
failure reaches the caller. (That the activations give the same bits with threads is in
tests/test_mlp_fast_path.py.)"""

from __future__ import annotations

import threading

import numpy as np
import pytest

from dove_ref import blocks
from tests.builders import elementwise_threads


@pytest.fixture(params=[1, 2, 3])
def n_threads(request):
    with elementwise_threads(request.param):
        yield request.param


@pytest.mark.parametrize("shape", [(1, 1, 1), (1, 700, 64), (5, 256, 64), (3, 9, 2**15 + 1), (2, 3, 5), (1, 5, 2**14)])
def test_every_row_is_visited_once_in_blocks_that_fit(n_threads, shape):
    L, R, d = shape
    visits = np.zeros((L, R), dtype=int)
    names, by_caller = set(), []

    def block(l, rows, tmp):
        assert tmp[0].shape == tmp[1].shape == (rows.stop - rows.start, d)
        assert tmp[0].size <= max(blocks.BLOCK_ELEMENTS, d)
        visits[l, rows] += 1  # disjoint rows: no two threads write one entry
        names.add(threading.current_thread().name)
        if threading.current_thread() is threading.main_thread():
            by_caller.append((l, rows.start))

    blocks.for_blocks(block, shape)
    assert np.array_equal(visits, np.ones((L, R), dtype=int))
    jobs = [(l, rows.start) for l, rows in blocks.row_blocks(shape)]
    assert by_caller == jobs[:: min(n_threads, len(jobs))]  # the caller's share, dealt out in turn
    assert 1 <= len(names) <= n_threads


@pytest.mark.parametrize(("shape", "count"), [((1, 1280, 64), 3), ((5, 256, 64), 5), ((1, 3, 2**15), 3),
                                              ((3, 1, 4), 3)])
def test_blocks_are_as_large_as_fit(shape, count):
    _, R, d = shape
    jobs = blocks.row_blocks(shape)
    assert len(jobs) == count
    assert all(rows.stop - rows.start == min(R, max(1, blocks.BLOCK_ELEMENTS // d)) for _, rows in jobs[:-1])


def test_a_workers_exception_reaches_the_caller_once_every_thread_stopped():
    done = []

    def block(l, rows, tmp):
        done.append(l)
        if l == 1:
            raise FloatingPointError(f"block {l}")

    with elementwise_threads(2), pytest.raises(FloatingPointError, match="block 1"):
        blocks.for_blocks(block, (4, 1, 3))  # blocks 1 and 3 go to the worker, which stops at 1
    assert sorted(done) == [0, 1, 2]


def test_workers_use_the_callers_floating_point_error_handling():
    def block(l, rows, tmp):
        np.exp(np.full(1, 1000.0 * l))  # overflows in block 1 only, the worker's

    with elementwise_threads(2), np.errstate(over="raise"), pytest.raises(FloatingPointError):
        blocks.for_blocks(block, (2, 1, 1))


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_set_threads_rejects_what_is_not_a_count(bad):
    with pytest.raises(ValueError, match="set_threads n: expected an integer >= 1"):
        blocks.set_threads(bad)
    assert blocks.threads() == 1


def test_as_lrd_refuses_an_array_that_reshape_would_copy():
    """In-place block work on a copy would be lost: as_lrd views a C-contiguous array or raises."""
    a = np.zeros((2, 3, 4))
    assert np.shares_memory(blocks.as_lrd(a, 2), a)
    with pytest.raises(ValueError, match="as_lrd: expected a C-contiguous array"):
        blocks.as_lrd(np.asfortranarray(a), 1)

"""Elementwise work on cache-sized blocks, in place, optionally shared among threads (used by `mlp`).

An activation and its derivative are chains of 1-7 ufuncs. On a whole (M, B, H) array, each ufunc
streams the array through memory and allocates a temporary as large (and fresh memory is slow to
fault in). On row blocks of at most BLOCK_ELEMENTS numbers, in place with one scratch buffer per
thread, the chain runs in the L2 cache. Every element goes through the same operations whatever the
blocking and whichever thread runs it, so the results are bit-for-bit those of the whole-array
expressions (tests/test_mlp_fast_path.py checks this with one thread and with several).

Threads (`set_threads`, 1 by default): the blocks are independent, and NumPy's ufuncs release the GIL,
so n threads share them. It pays where transcendental ufuncs are slow against the matrix products:
on the README's AMD EPYC, NumPy's float64 tanh and exp (its AVX2 loops) take 14-16 and 5.3-5.7 ns an
element, 2-2.7 times as long as PyTorch's. It needs OpenBLAS's idle threads to sleep soon after a
matrix product instead of spinning on the cores these threads need: OPENBLAS_THREAD_TIMEOUT=N (2^N
cycles of spinning; OpenBLAS's default is N = 28) in the environment before NumPy is imported, N = 14
in `examples/benchmark.py`. Without it, 2 threads made the hopper-size step slower, not faster
(README, Benchmark).
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor, wait

import numpy as np

from dove_ref.activations import Scratch
from dove_ref.checks import check_int

BLOCK_ELEMENTS = 2**15
"""Elements per block (256 KiB of float64): a block and its scratch fit in L2."""

BlockFn = Callable[[int, slice, Scratch], None]
"""block(l, rows, tmp): the work on rows `rows` of slice l of an (L, R, d) view, tmp being scratch."""

_pool: ThreadPoolExecutor | None = None  # n - 1 workers; the calling thread is the n-th
_threads = 1


def set_threads(n: int) -> int:
    """Share every elementwise block loop among n threads (1: the calling thread alone, the default).
    Process-wide, like `runs.keep_freed_memory`: only the owner of a process calls it. Returns the
    previous n. Same bits for every n."""
    global _pool, _threads
    n = check_int(n, "set_threads n", 1)
    previous = _threads
    if _pool is not None:
        _pool.shutdown()
    _pool = ThreadPoolExecutor(n - 1, thread_name_prefix="dove-blocks") if n > 1 else None
    _threads = n
    return previous


def threads() -> int:
    """The n of `set_threads`."""
    return _threads


def as_lrd(a: np.ndarray, L: int) -> np.ndarray:
    """A C-contiguous (..., d) array viewed as (L, R, d)."""
    if not a.flags.c_contiguous:  # reshape would copy it, and work done in place would be lost with the copy
        raise ValueError(f"as_lrd: expected a C-contiguous array, got strides {a.strides} for shape {a.shape}")
    return a.reshape(L, -1, a.shape[-1])


def row_blocks(shape: tuple[int, int, int]) -> list[tuple[int, slice]]:
    """The blocks (l, rows) that `for_blocks` covers an (L, R, d) array with, slice by slice: as many
    rows as fit in BLOCK_ELEMENTS (at least one), the last block of a slice holding the rest. (Smaller
    blocks, so that 2 threads get as many, made the pendulum-size step slower: README, Benchmark.)"""
    L, R, d = shape
    rows = max(1, min(R, BLOCK_ELEMENTS // d))
    return [(l, slice(r, min(r + rows, R))) for l in range(L) for r in range(0, R, rows)]


def for_blocks(block: BlockFn, shape: tuple[int, int, int]) -> None:
    """block(l, rows, tmp) on the `row_blocks` of an (L, R, d) array; with `set_threads(n)`, the blocks
    are dealt out among n threads in turn, and this returns when all are done."""
    jobs = row_blocks(shape)
    if not jobs:  # an empty array: nothing to do
        return
    rows, d = max(rs.stop - rs.start for _, rs in jobs), shape[2]
    n = min(_threads, len(jobs))
    if n == 1:
        _run(block, jobs, rows, d)
        return
    errors = np.geterr()  # the caller's floating-point error handling, for the workers too
    futures = [_pool.submit(_run, block, jobs[i::n], rows, d, errors) for i in range(1, n)]
    try:
        _run(block, jobs[::n], rows, d, errors)
    finally:
        wait(futures)  # no worker still writes into the arrays when this returns
    for future in futures:
        future.result()  # a worker's exception, raised here


def _run(block: BlockFn, jobs: list[tuple[int, slice]], rows: int, d: int, errors: dict | None = None) -> None:
    scratch = np.empty((2, rows, d))  # this thread's own: nothing is shared between threads or calls
    with np.errstate(**(errors or {})):
        for l, rs in jobs:
            m = rs.stop - rs.start
            block(l, rs, (scratch[0, :m], scratch[1, :m]))

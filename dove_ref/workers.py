"""Where a sweep's runs execute: processes on this machine's cores, or a Ray cluster (`sweep.sweep`).

Each run is `run_one`, an ordinary `runs.run` of one (variant, seed) in its own process, so its numbers are
those of the same run started alone with the same BLAS thread count. A local sweep's workers end with the
sweep that started them: when it is done, when a run fails or Ctrl-C stops it (they are terminated; each
run keeps the episodes it finished, checkpoints being written atomically), and when it is killed (they exit).
On Ray, a failed run or Ctrl-C cancels the tasks not yet ended. Both yield each run's summary as it ends.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from types import ModuleType

from dove_ref.checks import EnvDataError
from dove_ref.config import Config
from dove_ref.runs import keep_freed_memory, run, variant_config
from dove_ref.tasks import get_task

THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
"""The BLAS thread counts a sweep sets to 1 for its workers, unless the environment sets them."""


def run_config(task_name: str, variant: str, seed: int, overrides: dict) -> Config:
    """The Config of one run of a sweep: runs.variant_config with the overrides and the seed."""
    return variant_config(get_task(task_name), variant, {**overrides, "seed": seed})


def run_one(task_name: str, variant: str, seed: int, overrides: dict, out: str) -> dict:
    """One run of a sweep (a top-level function, so processes and Ray can call it): resumed from its
    checkpoint if it has one, else started afresh, over what an unfinished first episode left (`plan`
    has checked the directory)."""
    resume = (Path(out) / "checkpoint.npz").exists()
    try:
        return run(get_task(task_name), run_config(task_name, variant, seed, overrides), Path(out), variant=variant,
                   resume=resume, overwrite=not resume, quiet=True)
    except (EnvDataError, MemoryError) as err:  # which run it was, for the sweep's message
        kind = EnvDataError if isinstance(err, EnvDataError) else MemoryError  # not NumPy's, which takes more
        raise kind(f"{variant} seed {seed} ({out}): {err}") from None


def _init_worker(parent: int) -> None:
    """Initializer of a local sweep's workers: keep freed memory (runs.keep_freed_memory), ignore SIGINT
    (a Ctrl-C reaches the whole process group; the sweep terminates them) and exit with the sweep if it is
    killed (_stop_with)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    keep_freed_memory()
    _stop_with(parent)


def _stop_with(parent: int) -> None:
    """Exit when the sweep process that started this worker is gone. Without it,
    a sweep stopped by a signal (kill, a scheduler's timeout) leaves its workers running, still writing
    their run directories. Exiting mid-episode loses only that episode: checkpoints are written atomically."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def run_local(args: list[tuple], workers: int) -> Iterator[tuple[int, dict]]:
    """(i, summary of run_one(*args[i])) as each run ends, from `workers` spawned processes on this machine,
    one BLAS thread each unless the environment sets THREAD_VARS. An exception in a run, raised as soon as that
    run fails, or a KeyboardInterrupt terminates the workers."""
    # one BLAS thread per process when processes share the cores (set before the workers import numpy)
    for name in THREAD_VARS:
        os.environ.setdefault(name, "1")
    # spawned, not forked: a forked worker keeps the parent's BLAS threads, whatever the variables say
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=min(workers, len(args)), mp_context=context,
                               initializer=_init_worker, initargs=(os.getpid(),))
    # Ctrl-C is the sweep's to handle: the workers start with SIGINT ignored (inherited), so that one pressed
    # while they import raises no traceback in each
    with _sigint_ignored():
        futures = {pool.submit(run_one, *a): i for i, a in enumerate(args)}  # which starts the workers
    try:
        for future in as_completed(futures):
            yield futures[future], future.result()
    except BaseException:  # a failed run, Ctrl-C, or the consumer's GeneratorExit: waiting would let the
        with _sigint_ignored():  # other runs go on to their last episode; a second Ctrl-C must not cut this short
            _terminate(pool)
        raise
    pool.shutdown()


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored inside the block, where this thread can set it (the main thread's only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _terminate(pool: ProcessPoolExecutor) -> None:
    if hasattr(pool, "terminate_workers"):  # Python >= 3.14
        pool.terminate_workers()
        return
    for process in list(pool._processes.values()):  # what terminate_workers does, before it existed
        process.terminate()
    pool.shutdown(wait=True, cancel_futures=True)


def require_ray() -> ModuleType:
    """The ray module, or ImportError saying how to install it."""
    try:
        import ray
    except ImportError as err:
        raise ImportError('--ray needs ray: pip install -e ".[ray]"') from err
    return ray


def run_on_ray(args: list[tuple], address: str) -> Iterator[tuple[int, dict]]:
    """(i, summary of run_one(*args[i])) as each run ends, from Ray tasks of one CPU each on the cluster at
    `address` ("local": a local Ray instance), with a local sweep's BLAS thread counts. An exception in a
    run, or a KeyboardInterrupt, cancels the tasks not yet ended."""
    ray = require_ray()
    ray.init(address=None if address == "local" else address, ignore_reinit_error=True,
             runtime_env={"env_vars": {name: os.environ.get(name, "1") for name in THREAD_VARS}})  # as a local sweep
    remote = ray.remote(num_cpus=1)(run_one)
    pending = {remote.remote(*a): i for i, a in enumerate(args)}
    try:
        while pending:
            [done], _ = ray.wait(list(pending), num_returns=1)
            yield pending.pop(done), ray.get(done)
    except BaseException:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise

"""Stopping a sweep: SIGTERM, Ctrl-C (pressed twice, or in a sweep called from Python) and a failed run take the
sweep's workers with them."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.builders import ROOT
from tests.run_helpers import TINY, records


def _children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(c) for c in path.read_text().split()] if path.exists() else []


def _alive(pid: int) -> bool:
    status = Path(f"/proc/{pid}/status")
    return status.exists() and "\nState:\tZ" not in status.read_text()


def _workers(pid: int) -> list[int]:
    """The sweep's worker processes among pid's children (spawned by multiprocessing)."""
    return [c for c in _children(pid) if "spawn_main" in Path(f"/proc/{c}/cmdline").read_text()]


def _gone_within(pids: list[int], seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.2)
    return not any(_alive(p) for p in pids)


def _kill_survivors(pids: list[int]) -> None:
    """SIGKILL to those still alive: a failing test must not leave them behind."""
    for pid in pids:
        if _alive(pid):
            os.kill(pid, signal.SIGKILL)


needs_children = pytest.mark.skipif(not Path(f"/proc/{os.getpid()}/task/{os.getpid()}/children").exists(),
                                    reason="needs Linux's /proc/<pid>/task/<pid>/children")


def _after_first_episode(script: str, tmp_path: Path, **popen) -> tuple[subprocess.Popen, list[int]]:
    """A tiny run of 500 episodes into tmp_path/dove-seed0, as a sweep ("sweep"), `sweep.sweep` called from Python
    ("api") or the run script ("run"), started with these Popen arguments; once its first episode is recorded, the
    process and its sweep's workers."""
    tiny = [f"{k}={v}" for k, v in TINY.items() if not isinstance(v, tuple)]
    api = (f"from dove_ref.sweep import sweep; sweep('sparse_pendulum', ['dove'], [0], {str(tmp_path)!r}, "
           f"overrides={{'K': 500, **{TINY!r}}}, workers=1)")
    cmd = {"sweep": [sys.executable, "-m", "dove_ref.sweep", "sparse_pendulum", "--variants", "dove", "--seeds", "0",
                     "--workers", "1", "--out", str(tmp_path), "--episodes", "500", "--set", *tiny],
           "api": [sys.executable, "-c", api],
           "run": [sys.executable, "examples/sparse_pendulum.py", "--out", str(tmp_path / "dove-seed0"), "--episodes",
                   "500", *(f"--{item}" for item in tiny)]}[script]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, **popen)
    metrics = tmp_path / "dove-seed0" / "metrics.jsonl"
    deadline = time.monotonic() + 120
    while not (metrics.exists() and metrics.read_text().count("\n") >= 1):
        assert time.monotonic() < deadline and proc.poll() is None, f"the {script} never got going"
        time.sleep(0.2)
    return proc, _workers(proc.pid)


@needs_children
def test_workers_of_a_killed_sweep_stop(tmp_path):
    """A sweep stopped by SIGTERM (not Ctrl-C, which reaches the whole process group) takes its
    workers with it, instead of leaving them running and writing into the run directories."""
    proc, workers = _after_first_episode("sweep", tmp_path, stderr=subprocess.DEVNULL)
    assert workers, "no worker process found"
    proc.terminate()
    proc.wait(timeout=30)
    try:
        assert _gone_within(workers, 15), "the sweep's workers outlived it"
    finally:
        _kill_survivors(workers)


@needs_children
@pytest.mark.parametrize("script", ["sweep", "run"])
def test_ctrl_c_twice_stops_a_sweep_or_a_run_at_once_with_a_message_not_a_traceback(script, tmp_path):
    """Ctrl-C reaches the whole process group, workers included, and is often pressed twice: the second used to
    hang the sweep in its pool's shutdown, with its worker still running."""
    # its own process group, as a terminal's foreground job; SIGINT as a terminal leaves it (a shell's background
    # job, as CI may be, ignores it, and the ignoring would be inherited)
    proc, workers = _after_first_episode(script, tmp_path, stderr=subprocess.PIPE, text=True, start_new_session=True,
                                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert (script == "sweep") == bool(workers)
    try:
        for _ in range(2):
            os.killpg(proc.pid, signal.SIGINT)
            time.sleep(0.02)
        _, err = proc.communicate(timeout=30)
        lines = [line for line in err.splitlines() if line.strip()]  # no traceback, no resource warning
        assert proc.returncode == 130 and len(lines) == 1 and lines[0].startswith("# interrupted"), err
        assert _gone_within(workers, 15), "the sweep's worker outlived it"
    finally:
        _kill_survivors([proc.pid, *workers])


@needs_children
def test_ctrl_c_on_a_sweep_called_from_python_terminates_its_workers(tmp_path):
    """Outside the command line (a notebook, a script), the KeyboardInterrupt is the caller's: the workers must not
    go on to their last episode while the interpreter waits for them at exit."""
    proc, workers = _after_first_episode("api", tmp_path, stderr=subprocess.PIPE, text=True, start_new_session=True,
                                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert workers
    try:
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=30)
        assert proc.returncode != 0 and "KeyboardInterrupt" in err
        assert _gone_within(workers, 15), "the sweep's worker outlived it"
        assert len(records(tmp_path / "dove-seed0")) < 500
    finally:
        _kill_survivors([proc.pid, *workers])


def test_a_failed_run_terminates_the_other_workers_of_a_local_sweep(tmp_path):
    from dove_ref.workers import run_local

    overrides = {"K": 500, **TINY}
    args = [("sparse_pendulum", "dove", 0, overrides, str(tmp_path / "dove-seed0")),
            ("sparse_pendulum", "dove", 1, {**overrides, "gamma": 2.0}, str(tmp_path / "dove-seed1"))]  # fails
    started = time.monotonic()
    with pytest.raises(ValueError, match=r"Config\.gamma"):
        list(run_local(args, workers=2))
    workers = _workers(os.getpid())
    assert not any(_alive(w) for w in workers) and time.monotonic() - started < 60
    metrics = tmp_path / "dove-seed0" / "metrics.jsonl"  # the first run, stopped in or before its first episodes
    assert not metrics.exists() or len(records(tmp_path / "dove-seed0")) < 500

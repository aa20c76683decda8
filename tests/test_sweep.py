"""Sweeps: the same numbers as runs started alone, what a sweep does with the run directories it finds,
and its command line, checked before any worker starts."""

import dataclasses
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dove_ref import Config
from dove_ref.agent import record_keys
from dove_ref.plots import table, variant_table
from dove_ref.run_files import read_config, write_json
from dove_ref.runs import run
from dove_ref.sweep import check_variants, main, parse_overrides, plan, run_config, sweep
from dove_ref.tasks import TASKS
from tests.test_runs import ROOT, TINY, records, without_time

SET = ["--set", *(f"{k}={','.join(map(str, v)) if isinstance(v, tuple) else v}" for k, v in TINY.items())]
"""TINY as the sweep's --set items."""


def small(out: Path, *flags: str) -> list[str]:
    """A sweep command of one tiny dve run of one episode into `out`, then `flags`; a --variants, --seeds or
    --episodes among them replaces the command's own (a list flag may be given once)."""
    own = [*(["--variants", "dve"] if "--variants" not in flags else []),
           *(["--seeds", "0"] if "--seeds" not in flags else []),
           *(["--episodes", "1"] if "--episodes" not in flags else [])]
    return ["sparse_pendulum", *own, "--workers", "1", "--out", str(out), *SET, *flags]


def test_a_sweep_equals_its_runs_started_alone_and_skips_finished_runs(tmp_path, monkeypatch):
    overrides = {"K": 2, **TINY}
    summaries = sweep("sparse_pendulum", ["dove", "dve"], [0, 1], tmp_path / "sweep", overrides=overrides,
                      workers=2)
    assert [(s["variant"], s["seed"]) for s in summaries] == [("dove", 0), ("dove", 1), ("dve", 0), ("dve", 1)]
    alone = run(TASKS["sparse_pendulum"], Config(**{**TINY, "K": 2, "seed": 1, "beta": 0.0}), tmp_path / "alone",
                variant="dve", quiet=True)
    assert alone["returns"] == summaries[3]["returns"]
    assert without_time(records(tmp_path / "alone")) == without_time(records(tmp_path / "sweep" / "dve-seed1"))
    assert summaries[0]["returns"] != summaries[1]["returns"]  # different seeds, different runs
    again = sweep("sparse_pendulum", ["dove", "dve"], [0, 1], tmp_path / "sweep", overrides=overrides, workers=2)
    assert again == summaries  # nothing re-ran: the summaries (with their timings) are the saved ones
    rows = table(tmp_path / "sweep", summaries, "return").splitlines()
    assert len(rows) == 2 + 4 and rows[5].startswith("| dve | 1 | ")
    cells, returns = rows[5].split(" | "), summaries[3]["returns"]
    assert cells[3] == " ".join(f"{r:.3g}" for r in returns) and cells[4] == f"{np.mean(returns):.3g}"
    dve_tails = [np.mean(s["returns"]) for s in summaries[2:]]  # 2 episodes each, so the last 3 are all of them
    assert variant_table(tmp_path / "sweep", summaries, "return").splitlines()[3] == (
        f"| dve | 2 | {np.mean(dve_tails):.3g} | {min(dve_tails):.3g} | {max(dve_tails):.3g} |")
    mixed = tmp_path / "mixed"  # seed 1 as if stopped in its first episode: no episode, so no mean and no range
    for seed, text in ((0, (tmp_path / "sweep" / "dve-seed0" / "metrics.jsonl").read_text()), (1, "")):
        (mixed / f"dve-seed{seed}").mkdir(parents=True)
        (mixed / f"dve-seed{seed}" / "metrics.jsonl").write_text(text)
    assert variant_table(mixed, summaries[2:], "return").endswith("| dve | 2 | - | - | - |")
    stopped = dict(summaries[3], stopped="diverged")  # and in the run's own row, no nan either
    row = table(mixed, [stopped], "return", goal=False).splitlines()[2]
    assert row.startswith("| dve | 1 | (stopped: diverged) | - | ")
    with pytest.raises(ValueError, match="metric 'no_such_key' is not in the records"):
        table(tmp_path / "sweep", summaries, "no_such_key")


def test_sweep_on_a_local_ray_instance_equals_its_runs_started_alone(tmp_path, capsys):
    pytest.importorskip("ray", reason="ray is not installed (pip install -e '.[ray]')")
    overrides = {"K": 2, **TINY}
    summaries = sweep("sparse_pendulum", ["dove", "dve"], [1], tmp_path / "sweep", overrides=overrides,
                      ray_address="local")
    assert [(s["variant"], s["seed"], s["finished"]) for s in summaries] == [("dove", 1, True), ("dve", 1, True)]
    done = sorted(line for line in capsys.readouterr().out.splitlines() if line.startswith("# done "))
    assert [line.split(":")[0] for line in done] == ["# done dove seed 1", "# done dve seed 1"]  # as each ends
    alone = run(TASKS["sparse_pendulum"], Config(**{**overrides, "seed": 1, "beta": 0.0}), tmp_path / "alone",
                variant="dve", quiet=True)
    assert alone["returns"] == summaries[1]["returns"]
    assert without_time(records(tmp_path / "alone")) == without_time(records(tmp_path / "sweep" / "dve-seed1"))
    again = sweep("sparse_pendulum", ["dove", "dve"], [1], tmp_path / "sweep", overrides=overrides,
                  ray_address="local")
    assert again == summaries  # the finished runs were skipped: their saved summaries, timings and all
    assert "# done " not in capsys.readouterr().out


def test_a_sweep_on_ray_yields_each_run_as_it_ends_and_cancels_the_rest_when_one_fails(tmp_path, monkeypatch):
    """workers.run_on_ray with a stand-in run_one (a local function: Ray pickles it by value) that sleeps
    `seed` seconds and then writes `out`: the shorter run comes first, and a failed run raises at once, the
    other cancelled (it never writes its file) rather than left running."""
    pytest.importorskip("ray", reason="ray is not installed (pip install -e '.[ray]')")
    from dove_ref import workers

    def sleeper(task_name, variant, seed, overrides, out):
        import time
        from pathlib import Path

        time.sleep(seed)
        if variant == "fails":
            raise RuntimeError(f"run {seed} failed")
        Path(out).write_text("ended")
        return {"seed": seed}

    monkeypatch.setattr(workers, "run_one", sleeper)
    a, b, c = (str(tmp_path / name) for name in "abc")
    assert list(workers.run_on_ray([("t", "ok", 4, {}, a), ("t", "ok", 0, {}, b)], "local")) == [
        (1, {"seed": 0}), (0, {"seed": 4})]
    start = time.perf_counter()
    with pytest.raises(Exception, match="run 1 failed"):
        list(workers.run_on_ray([("t", "fails", 1, {}, a), ("t", "ok", 6, {}, c)], "local"))
    time.sleep(max(0.0, start + 10 - time.perf_counter()))  # past the 6 s the other run would take
    assert not Path(c).exists()


def test_an_env_failing_mid_run_on_ray_stops_the_sweep_with_the_runs_message_alone(tmp_path, capsys):
    # Ray's error carries the remote traceback in its text: the sweep prints the run's own message
    pytest.importorskip("ray", reason="ray is not installed (pip install -e '.[ray]')")
    from tests.bad_env import ENV_ID

    with pytest.raises(SystemExit) as failed:
        main([ENV_ID, "--variants", "dve", "--seeds", "0", "--episodes", "2", "--ray", "local", "--out",
              str(tmp_path), *SET])
    assert str(failed.value.code) == (f"# failed: dve seed 0 ({tmp_path / 'dve-seed0'}): episode 2, step 1: env.step: "
                                      "reward: expected finite values, found 1 NaN/inf (first at index (): nan)\n"
                                      "# stopped: once the env is mended, the same command resumes the runs")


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


def test_sweep_set_values_are_read_as_the_run_scripts_flags_and_checked_before_any_run(capsys, tmp_path):
    task = TASKS["sparse_mountain_car"]
    assert parse_overrides(task, ["value_hidden=128", "policy_hidden=32,16", "gamma=0.9", "B=50",
                                  "clip_rollout_states=true", "N=none"]) == {
        "value_hidden": (128,), "policy_hidden": (32, 16), "gamma": 0.9, "B": 50, "clip_rollout_states": True,
        "N": None}
    for item, message in (("bogus=1", "with a Config field, got 'bogus=1'"), ("gamma", "got 'gamma'"),
                          ("gamma=2", "Config.gamma"),
                          ("clip_rollout_states=yes", "--set clip_rollout_states=yes: expected true or false"),
                          ("B=abc", "--set B=abc: expected an integer, got 'abc'"),
                          ("model_hidden=abc", "--set model_hidden=abc: expected hidden widths"),
                          ("N=many", "--set N=many: expected an integer or none")):
        with pytest.raises(SystemExit):
            main(["sparse_mountain_car", "--set", item, "--out", str(tmp_path)])
        assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []  # nothing ran


def test_the_sweep_command_prints_a_table_per_metric_and_names_a_wrong_one(capsys, tmp_path):
    argv = ["sparse_pendulum", "--variants", "dve", "--seeds", "0", "--episodes", "1", "--workers", "1",
            "--out", str(tmp_path), "--set", *(f"{k}={','.join(map(str, v)) if isinstance(v, tuple) else v}"
                                                for k, v in TINY.items())]
    main([*argv, "--metric", "return", "sigma"])
    out = capsys.readouterr().out
    assert "| variant | seed | first reward episode | return per episode |" in out
    assert "| sigma per episode |" in out and "\n| dve | 0 | " in out
    assert "| variant | runs | sigma, mean of the last 3 episodes over the runs | lowest | highest |" in out
    assert set(records(tmp_path / "dve-seed0")[0]) == set(record_keys(TASKS["sparse_pendulum"].info_keys))
    with pytest.raises(SystemExit):
        main([*argv, "--metric", "sigmaa"])
    assert "--metric sigmaa: not a key of sparse_pendulum's records; expected one of episode, return," in (
        capsys.readouterr().err)


def test_a_wrong_metric_or_a_missing_ray_stops_the_sweep_before_any_run(tmp_path, monkeypatch, capsys):
    with pytest.raises(SystemExit):
        main(small(tmp_path, "--metric", "return", "mean_x_velocity"))  # the hopper's, not the pendulum's
    assert "--metric mean_x_velocity: not a key of sparse_pendulum's records" in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    with pytest.raises(SystemExit):
        main(small(tmp_path, "--ray", "local"))
    assert '--ray needs ray: pip install -e ".[ray]"' in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []




def test_a_sweep_continues_a_finished_run_to_more_episodes_and_refuses_another_config(tmp_path, capsys):
    out = tmp_path / "sweep"
    sweep("sparse_pendulum", ["dve"], [0], out, overrides={"K": 1, **TINY}, workers=1)
    grown = sweep("sparse_pendulum", ["dve"], [0], out, overrides={"K": 2, **TINY}, workers=1)
    assert grown[0]["episodes"] == 2 and read_config(out / "dve-seed0").K == 2
    run(TASKS["sparse_pendulum"], Config(**{**TINY, "K": 2, "beta": 0.0}), tmp_path / "alone", quiet=True)
    assert without_time(records(out / "dve-seed0")) == without_time(records(tmp_path / "alone"))
    with pytest.raises(ValueError, match=r"dve-seed0: B: 2 in the run, 3 given; model_steps: 3 in the run, 4 given"):
        sweep("sparse_pendulum", ["dve"], [0], out, overrides={**TINY, "K": 2, "B": 3, "model_steps": 4}, workers=1)
    with pytest.raises(ValueError, match="K: 2 episodes in the run, 1 given"):
        sweep("sparse_pendulum", ["dve"], [0], out, overrides={**TINY, "K": 1}, workers=1)
    (out / "dve-seed0" / "summary.json").unlink()  # as if stopped: the same message, from the parent process
    with pytest.raises(SystemExit):
        main(["sparse_pendulum", "--variants", "dve", "--seeds", "0", "--episodes", "2", "--workers", "1", "--out",
              str(out), *("B=3" if item.startswith("B=") else item for item in SET)])
    assert "dve-seed0: B: 2 in the run, 3 given" in capsys.readouterr().err
    assert len(records(out / "dve-seed0")) == 2
    # a resume continues the checkpoint's Config: a config.json written over by other means does not hide it
    config_json = out / "dve-seed0" / "config.json"
    config_json.write_text(config_json.read_text().replace('"B": 2', '"B": 3'))
    with pytest.raises(ValueError, match=r"dve-seed0: B: 2 in the run, 3 given"):
        plan("sparse_pendulum", ["dve"], [0], out, {**TINY, "K": 3, "B": 3})


def test_set_refuses_seed_k_and_what_contradicts_a_variant(tmp_path, capsys):
    task = TASKS["sparse_pendulum"]
    for item, flag in (("seed=5", "--seeds"), ("K=2", "--episodes")):
        with pytest.raises(ValueError, match=f"is set by {flag}, not --set"):
            parse_overrides(task, [item])
    for variants, overrides, match in ((["dve"], {"beta": 1.0}, "the variant dve has beta = 0.0"),
                                       (["dove", "single"], {"M": 3}, "the variant single has M = 1"),
                                       (["dove"], {"beta": 0.0}, r"^beta=0.0: not a dove run"),
                                       (["dve"], {"M": 1}, r"^M=1: not a dve run \(dove: beta > 0")):
        with pytest.raises(ValueError, match=match):
            check_variants(variants, overrides)
    check_variants(["dove"], {"beta": 2.0, "M": 10})  # the README's probes: dove's own beta and M may change
    check_variants(["dove", "dve"], {"M": 10})
    with pytest.raises(SystemExit):
        main(small(tmp_path, "beta=1"))  # small() sweeps dve
    assert "beta=1.0: the variant dve has beta = 0.0" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("flags, message", [
    (["--seeds", "0", "0"], "--seeds: 0 given more than once"),
    (["--variants", "dve", "dve"], "--variants: dve given more than once"),
    (["--episodes", "0"], "argument --episodes: expected an integer >= 1, got '0'"),
    (["--episodes", "²"], "argument --episodes: expected an integer >= 1, got '²'"),  # a digit to str.isdigit
    (["--seeds", "-1"], "argument --seeds: expected a seed, an integer >= 0, got '-1'"),
    (["--workers", "0"], "argument --workers: expected an integer >= 1, got '0'"),
    (["--workers", "-1"], "argument --workers: expected an integer >= 1, got '-1'"),
])
def test_sweep_arguments_are_checked_before_any_worker_starts(flags, message, tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(small(tmp_path, *flags))
    assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_a_sweep_out_that_cannot_be_made_is_an_error_before_any_worker_starts(tmp_path, capsys):
    (tmp_path / "file").write_text("not a directory")
    with pytest.raises(SystemExit):
        main(small(tmp_path / "file" / "sweep"))
    assert f"{tmp_path / 'file' / 'sweep'}: cannot make this directory" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_a_sweep_out_of_an_empty_name_is_a_usage_error(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as refused:
        main(["sparse_pendulum", "--out", ""])
    assert refused.value.code == 2 and "argument --out: expected a directory, got ''" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(("flags", "message"), [
    (["--set", "T=2"], "--set given twice; give all its values after one --set"),  # SET is one --set already
    (["--seeds", "1", "--seeds", "2"], "--seeds given twice"),
    (["--metric", "return", "--metric", "goal_steps"], "--metric given twice"),
])
def test_a_list_flag_given_twice_is_refused_not_cut_to_its_last_use(flags, message, tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(small(tmp_path, *flags))
    assert message in capsys.readouterr().err and list(tmp_path.iterdir()) == []


def test_a_field_given_twice_in_set_is_refused(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["sparse_pendulum", "--seeds", "0", "--out", str(tmp_path), "--set", "B=2", "T=3", "B=3"])
    assert "--set: B given twice (B=2 and B=3); expected each field once" in capsys.readouterr().err


@pytest.mark.parametrize(("damage", "message"), [
    (lambda d: d.write_text("not a run"), r"dve-seed0: a file where the sweep keeps that run's directory"),
    (lambda d: (d.mkdir(), (d / "config.json").write_text("[]")),
     r"dve-seed0/config.json: cannot be read as a run's Config \(expected an object"),
    (lambda d: (d.mkdir(), (d / "config.json").write_text("{")),
     r"dve-seed0/config.json: expected a run's Config in JSON"),
])
def test_foreign_files_where_a_sweep_keeps_its_runs_are_named_before_any_worker_starts(damage, message, tmp_path,
                                                                                      capsys):
    damage(tmp_path / "dve-seed0")
    with pytest.raises(SystemExit):
        main(small(tmp_path))
    assert re.search(message, capsys.readouterr().err)


def test_sweep_plot_without_matplotlib_fails_before_any_worker_starts(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib raises ImportError
    with pytest.raises(SystemExit):
        main(small(tmp_path, "--plot"))
    assert 'figures need matplotlib: pip install -e ".[plot]"' in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_the_sweep_plot_draws_the_runs_of_its_summary_and_names_a_directory_without_one(tmp_path, capsys):
    pytest.importorskip("matplotlib", reason="matplotlib is not installed (pip install -e '.[plot]')")
    from dove_ref import plots

    sweep("sparse_pendulum", ["dove", "dve"], [0], tmp_path, overrides={"K": 1, **TINY}, workers=1)
    main(["sparse_pendulum", "--variants", "dve", "--seeds", "0", "--episodes", "1", "--out", str(tmp_path), *SET])
    (tmp_path / "dove-seed0" / "metrics.jsonl").unlink()  # not a run of the latest command: not drawn
    assert plots.plot_sweep(tmp_path).name == "learning_curves_return.png"
    (tmp_path / "empty").mkdir()
    for directory, message in ((tmp_path / "empty", "no summary.json; expected the --out directory of a sweep"),
                               (tmp_path / "dve-seed0", "expected a sweep's list of run summaries, got a single run"),
                               (tmp_path / "missing", "no such directory")):
        with pytest.raises(SystemExit):
            plots.main(["--sweep", str(directory)])
        assert message in capsys.readouterr().err
    with pytest.raises(SystemExit):
        plots.main([str(tmp_path)])
    assert "no metrics.jsonl; expected a run directory; it is a sweep's: add --sweep" in capsys.readouterr().err
    plots.main(["--sweep", str(tmp_path), "--metric", "return", "goal_steps"])
    assert capsys.readouterr().out.split() == [str(tmp_path / f"learning_curves_{m}.png") for m in ("return",
                                                                                                     "goal_steps")]


def test_a_table_of_a_task_without_a_goal_has_no_reward_column(tmp_path):
    summaries = sweep("sparse_pendulum", ["dve"], [0], tmp_path, overrides={"K": 1, **TINY}, workers=1)
    header, rule, row = table(tmp_path, summaries, "return", goal=False).splitlines()
    assert header == "| variant | seed | return per episode | mean, last 3 | seconds |" and rule.count("|") == 6
    assert row.count("|") == 6


def test_a_sweep_resumes_a_run_stopped_before_its_episodes_were_done(tmp_path):
    """A run of K=2 stopped after episode 1 has config.json's K but is not finished: resumed, not skipped."""
    out, overrides = tmp_path / "sweep", {"K": 2, **TINY}
    directory, cfg = out / "dve-seed0", run_config("sparse_pendulum", "dve", 0, {**overrides, "K": 1})
    run(TASKS["sparse_pendulum"], cfg, directory, variant="dve", quiet=True)
    # config.json and summary.json as a K=2 run writes them after its first episode
    write_json(directory / "config.json", dataclasses.replace(cfg, K=2).to_dict())
    summary = json.loads((directory / "summary.json").read_text())
    write_json(directory / "summary.json", {**summary, "finished": False})
    assert plan("sparse_pendulum", ["dve"], [0], out, overrides) == [("dve", 0, directory, "resume")]
    resumed = sweep("sparse_pendulum", ["dve"], [0], out, overrides=overrides, workers=1)
    assert resumed[0]["episodes"] == 2 and resumed[0]["finished"]


def test_a_sweep_refuses_the_run_of_another_task_with_the_same_config(tmp_path):
    cfg = run_config("sparse_pendulum", "dve", 0, {"K": 1, **TINY})
    run(TASKS["sparse_pendulum"], cfg, tmp_path / "dve-seed0", variant="dve", quiet=True)
    same = {k: v for k, v in dataclasses.asdict(cfg).items() if k != "seed"}
    assert run_config("sparse_mountain_car", "dve", 0, same) == cfg  # only the task tells them apart
    with pytest.raises(ValueError, match=r"dve-seed0: a run of sparse_pendulum, not sparse_mountain_car\. Give"):
        plan("sparse_mountain_car", ["dve"], [0], tmp_path, same)


def test_a_sweep_starts_over_a_run_stopped_in_its_first_episode(tmp_path):
    """Such a run left config.json, an empty metrics.jsonl and maps/ep000.npz, but no checkpoint to resume."""
    overrides = {"K": 1, **TINY}
    directory = tmp_path / "dve-seed0"
    directory.mkdir()
    write_json(directory / "config.json", run_config("sparse_pendulum", "dve", 0, overrides).to_dict())
    (directory / "metrics.jsonl").write_text("")
    (directory / "maps").mkdir()
    np.savez(directory / "maps" / "ep000.npz", value=np.zeros(2))
    assert plan("sparse_pendulum", ["dve"], [0], tmp_path, overrides) == [("dve", 0, directory, "run")]
    summaries = sweep("sparse_pendulum", ["dve"], [0], tmp_path, overrides=overrides, workers=1)
    assert summaries[0]["episodes"] == 1 and summaries[0]["finished"]
    assert [r["episode"] for r in records(directory)] == [1]


def fake_sweep(out: Path, returns: dict[tuple[str, int], list[float]]) -> list[dict]:
    """A sweep directory whose runs (variant, seed) have these returns, and its summary.json."""
    summaries = []
    for (variant, seed), values in returns.items():
        directory = out / f"{variant}-seed{seed}"
        directory.mkdir(parents=True)
        (directory / "metrics.jsonl").write_text(
            "".join(json.dumps({"episode": i, "return": r}) + "\n" for i, r in enumerate(values, 1)))
        summaries.append({"variant": variant, "seed": seed, "first_reward_episode": None, "seconds": 1.0})
    write_json(out / "summary.json", summaries)
    return summaries


def test_the_tables_average_the_last_episodes_of_a_run_longer_than_last(tmp_path):
    summaries = fake_sweep(tmp_path, {("dve", 0): [1.0, 2.0, 3.0, 4.0, 5.0], ("dve", 1): [10.0]})
    rows = table(tmp_path, summaries, "return", goal=False).splitlines()
    assert rows[2:] == ["| dve | 0 | 1 2 3 4 5 | 4 | 1 |", "| dve | 1 | 10 | 10 | 1 |"]
    assert variant_table(tmp_path, summaries, "return").splitlines()[2] == "| dve | 2 | 7 | 4 | 10 |"


def test_the_sweep_plot_draws_mean_and_std_over_seeds_to_the_longest_run(tmp_path, monkeypatch):
    """A run stopped early (diverged) leaves the others' episodes after its last one to be drawn."""
    pytest.importorskip("matplotlib", reason="matplotlib is not installed (pip install -e '.[plot]')")
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from dove_ref import plots

    fake_sweep(tmp_path, {("dove", 0): [1.0, 2.0, 3.0], ("dove", 1): [3.0, 6.0]})
    bands, fill_between = [], Axes.fill_between

    def record(ax, x, y1, y2, **kwargs):
        bands.append((x, y1, y2))
        return fill_between(ax, x, y1, y2, **kwargs)

    monkeypatch.setattr(Axes, "fill_between", record)
    figures = []
    monkeypatch.setattr(Figure, "savefig", lambda fig, *_, **__: figures.append(fig))
    plots.plot_sweep(tmp_path)
    [(episodes, low, high)] = bands
    assert episodes.tolist() == [1, 2, 3] and low.tolist() == [1.0, 2.0, 3.0] and high.tolist() == [3.0, 6.0, 3.0]
    [ax] = figures[0].axes
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["dove (2 seeds; 1 shorter, averaged while they "
                                                                   "ran)"]
    assert ax.get_ylabel() == "episodic return" and "mean over seeds, shaded ± 1 std" in ax.get_title()
    assert all(float(t).is_integer() for t in ax.get_xticks())


def test_the_sweep_plot_says_which_runs_stopped_and_draws_a_one_episode_run(tmp_path, monkeypatch):
    # every seed stopped, or all at one episode: the legend said nothing; a one-episode curve had no marker to show
    # it, and its episode ticks ran 0.96, 0.98, ...
    pytest.importorskip("matplotlib", reason="matplotlib is not installed (pip install -e '.[plot]')")
    from matplotlib.figure import Figure

    from dove_ref import plots

    summaries = fake_sweep(tmp_path, {("dove", 0): [], ("dove", 1): [], ("dve", 0): [2.0], ("single", 0): [1.0]})
    for summary in summaries[:2]:
        summary["stopped"] = "J past its bound"
    write_json(tmp_path / "summary.json", summaries)
    figures = []
    monkeypatch.setattr(Figure, "savefig", lambda fig, *_, **__: figures.append(fig))
    plots.plot_sweep(tmp_path)
    [ax] = figures[0].axes
    assert [t.get_text() for t in ax.get_legend().get_texts()] == [
        "dove (2 seeds; 2 stopped on the divergence check): no episode finished", "dve (1 seed)", "single (1 seed)"]
    assert [line.get_marker() for line in ax.get_lines()] == ["o", "s", "D"]  # each variant its own
    assert [line.get_xdata().tolist() for line in ax.get_lines()] == [[], [1], [1]]
    assert 1.0 in ax.get_xticks() and all(float(t).is_integer() for t in ax.get_xticks())


def test_a_sweep_summary_of_other_entries_is_named_not_a_key_error(tmp_path):
    from dove_ref.plots import sweep_summaries

    for text, match in (('[{"a": 1}]', "each with its variant and seed"), ("[", "in JSON")):
        (tmp_path / "summary.json").write_text(text)
        with pytest.raises(ValueError, match=f"summary.json: expected a sweep's list of run summaries.*{match}"):
            sweep_summaries(tmp_path)


def test_a_sweep_skips_a_stopped_run_asked_for_more_episodes(tmp_path):
    """A run stopped on the divergence check would stop again: it counts as finished, whatever K."""
    out = tmp_path / "sweep"
    directory = out / "dve-seed0"
    run(TASKS["sparse_pendulum"], run_config("sparse_pendulum", "dve", 0, {"K": 1, **TINY}), directory,
        variant="dve", quiet=True)
    summary = json.loads((directory / "summary.json").read_text())
    write_json(directory / "summary.json", {**summary, "stopped": "policy objective J (eq. 6) = 1e9 exceeds ..."})
    assert plan("sparse_pendulum", ["dve"], [0], out, {"K": 2, **TINY}) == [("dve", 0, directory, "skip")]


def test_a_sweep_refuses_an_out_that_holds_a_run_and_a_run_refuses_a_sweeps_directory(tmp_path):
    """Either would write its summary.json over the other's (and --overwrite would remove the sweep's)."""
    overrides = {"K": 1, **TINY}
    run_dir, sweep_dir = tmp_path / "run", tmp_path / "sweep"
    run(TASKS["sparse_pendulum"], run_config("sparse_pendulum", "dve", 0, overrides), run_dir, variant="dve",
        quiet=True)
    kept = (run_dir / "summary.json").read_text()
    with pytest.raises(ValueError, match=r"run holds a run \(checkpoint.npz, config.json, maps, metrics.jsonl, "
                                         r"summary.json\), not a sweep's runs; give the sweep another --out"):
        plan("sparse_pendulum", ["dve"], [0], run_dir, overrides)
    assert (run_dir / "summary.json").read_text() == kept
    sweep("sparse_pendulum", ["dve"], [0], sweep_dir, overrides=overrides, workers=1)
    assert plan("sparse_pendulum", ["dve"], [0], sweep_dir, overrides) == [("dve", 0, sweep_dir / "dve-seed0",
                                                                           "skip")]
    cfg = run_config("sparse_pendulum", "dve", 0, overrides)
    for resume, overwrite in ((False, False), (False, True), (True, False)):
        with pytest.raises(ValueError, match=r"sweep is a sweep's directory \(its summary.json lists the sweep's "
                                             r"runs\); a run of the sweep is in .*sweep/<variant>-seed<seed>"):
            run(TASKS["sparse_pendulum"], cfg, sweep_dir, variant="dve", quiet=True, resume=resume,
                overwrite=overwrite)
    assert isinstance(json.loads((sweep_dir / "summary.json").read_text()), list)
    (sweep_dir / "summary.json").write_text("[{")  # damaged, neither a run's nor a sweep's: written over
    assert plan("sparse_pendulum", ["dve"], [0], sweep_dir, overrides)[0][3] == "skip"

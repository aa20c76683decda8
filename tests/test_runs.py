"""Run directories, resume and sweeps: what a researcher relies on when a run is stopped and started."""

import dataclasses
import json
import os
import platform
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dove_ref import Config
from dove_ref.checkpoint import load_checkpoint
from dove_ref.runs import Task, keep_freed_memory, run
from dove_ref.sweep import sweep, table
from dove_ref.tasks import TASKS

ROOT = Path(__file__).resolve().parents[1]
TINY = {"B": 2, "model_steps": 3, "batch_size": 8, "model_batch_size": 32, "model_hidden": (8,),
        "policy_hidden": (8,), "value_hidden": (8,)}


def tiny_task(name: str = "sparse_pendulum") -> Task:
    task = TASKS[name]
    return Task(task.name, task.env_id, Config(K=3, **TINY), task.env_kwargs, task.plane, task.info_keys)


def records(path: Path) -> list[dict]:
    return [json.loads(line) for line in (path / "metrics.jsonl").read_text().splitlines()]


def without_time(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]


def test_a_resumed_run_equals_the_uninterrupted_run_bit_for_bit(tmp_path):
    task = tiny_task()
    run(task, task.config, tmp_path / "straight", quiet=True)
    run(task, dataclasses.replace(task.config, K=1), tmp_path / "stopped", quiet=True)
    run(task, task.config, tmp_path / "stopped", resume=True, quiet=True)
    assert without_time(records(tmp_path / "straight")) == without_time(records(tmp_path / "stopped"))
    env = task.make_env()
    a = load_checkpoint(tmp_path / "straight" / "checkpoint.npz", env.observation_space, env.action_space)
    b = load_checkpoint(tmp_path / "stopped" / "checkpoint.npz", env.observation_space, env.action_space)
    for net in ("policy", "value", "model"):
        for key, value in getattr(a, net).items():
            assert np.array_equal(value, getattr(b, net)[key]), (net, key)
    assert np.array_equal(a.memory.s, b.memory.s) and a.episode == b.episode == 3


def test_resume_refuses_different_flags(tmp_path):
    task = tiny_task()
    run(task, dataclasses.replace(task.config, K=1), tmp_path, quiet=True)
    other = dataclasses.replace(task.config, beta=1.0)
    with pytest.raises(ValueError, match="--resume"):
        run(task, other, tmp_path, resume=True, quiet=True)


def test_run_directory_holds_the_documented_files(tmp_path):
    task = tiny_task()
    summary = run(task, task.config, tmp_path, quiet=True)
    assert Config.from_dict(json.loads((tmp_path / "config.json").read_text())) == task.config
    rows = records(tmp_path)
    assert [r["episode"] for r in rows] == [1, 2, 3]
    for key in ("return", "goal_steps", "seconds", "model_loss", "value_loss", "J", "sigma", "explained_variance",
                "s0_at_bounds", "value_loop_gain"):
        assert all(np.isfinite(r[key]) for r in rows), key
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert saved == summary and saved["returns"] == [r["return"] for r in rows]
    assert saved["first_reward_episode"] is None and saved["finished"]
    assert sorted(p.name for p in (tmp_path / "maps").iterdir()) == [f"ep00{i}.npz" for i in range(4)]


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
    with pytest.raises(ValueError, match="metric 'no_such_key' is not in the records"):
        table(tmp_path / "sweep", summaries, "no_such_key")


def test_sweep_on_a_local_ray_instance(tmp_path):
    pytest.importorskip("ray", reason="ray is not installed (pip install -e '.[ray]')")
    summaries = sweep("sparse_pendulum", ["dove"], [0], tmp_path, overrides={"K": 1, **TINY}, ray_address="local")
    assert summaries[0]["finished"]


def test_the_example_script_runs_and_prints_one_line_per_episode(tmp_path):
    flags = ["--episodes", "2", "--B", "2", "--model_steps", "3", "--model_hidden", "8", "--policy_hidden", "8",
             "--value_hidden", "8", "--batch_size", "8", "--out", str(tmp_path)]
    out = subprocess.run([sys.executable, str(ROOT / "examples" / "sparse_pendulum.py"), *flags],
                         capture_output=True, text=True, check=True, cwd=tmp_path).stdout
    lines = [line for line in out.splitlines() if line.startswith("episode=")]
    assert [line.split()[0] for line in lines] == ["episode=1", "episode=2"]
    assert "goal_steps=" in lines[0] and "seconds=" in lines[0]
    assert json.loads((tmp_path / "summary.json").read_text())["episodes"] == 2


def test_the_mujoco_example_runs_reacher_v5(tmp_path):
    """Through the `mujoco` extra; also guards against a script that shadows the mujoco package (a file
    examples/mujoco.py did: the script's directory comes first on sys.path)."""
    pytest.importorskip("mujoco", reason="mujoco is not installed (pip install -e '.[mujoco]')")
    flags = ["reacher_mujoco", "--episodes", "1", "--B", "2", "--model_steps", "3", "--model_hidden", "8",
             "--policy_hidden", "8", "--value_hidden", "8", "--batch_size", "8", "--out", str(tmp_path)]
    subprocess.run([sys.executable, str(ROOT / "examples" / "mujoco_tasks.py"), *flags],
                   capture_output=True, text=True, check=True, cwd=tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["episodes"] == 1 and summary["env_id"] == "Reacher-v5"


def test_the_mujoco_example_prints_its_usage_without_mujoco():
    script = str(ROOT / "examples" / "mujoco_tasks.py")
    helped = subprocess.run([sys.executable, script, "--help"], capture_output=True, text=True)
    assert helped.returncode == 0 and "reacher_mujoco" in helped.stdout and "TASK --help" in helped.stdout
    wrong = subprocess.run([sys.executable, script, "pendulum"], capture_output=True, text=True)
    assert wrong.returncode == 1 and wrong.stderr.startswith("usage: python examples/mujoco_tasks.py")


def test_random_baseline_prints_a_line_per_seed():
    out = subprocess.run([sys.executable, str(ROOT / "examples" / "random_baseline.py"), "sparse_pendulum",
                          "--episodes", "2", "--seeds", "0", "1"], capture_output=True, text=True, check=True).stdout
    lines = out.splitlines()
    assert len(lines) == 2 and all("policy=random" in line and "mean_return=" in line for line in lines)


def _children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(c) for c in path.read_text().split()] if path.exists() else []


def _alive(pid: int) -> bool:
    status = Path(f"/proc/{pid}/status")
    return status.exists() and "\nState:\tZ" not in status.read_text()


def test_workers_of_a_killed_sweep_stop(tmp_path):
    """A sweep stopped by SIGTERM (not Ctrl-C, which reaches the whole process group) takes its
    workers with it, instead of leaving them running and writing into the run directories."""
    if not Path(f"/proc/{os.getpid()}/task/{os.getpid()}/children").exists():
        pytest.skip("needs Linux's /proc/<pid>/task/<pid>/children")
    tiny = [f"{k}={v}" for k, v in TINY.items() if not isinstance(v, tuple)]
    cmd = [sys.executable, "-m", "dove_ref.sweep", "sparse_pendulum", "--variants", "dove", "--seeds", "0",
           "--episodes", "500", "--workers", "1", "--out", str(tmp_path), "--set", *tiny]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    metrics = tmp_path / "dove-seed0" / "metrics.jsonl"
    deadline = time.monotonic() + 120
    while not (metrics.exists() and metrics.read_text().count("\n") >= 1):
        assert time.monotonic() < deadline and proc.poll() is None, "the sweep never got going"
        time.sleep(0.2)
    workers = [c for c in _children(proc.pid) if "spawn_main" in Path(f"/proc/{c}/cmdline").read_text()]
    assert workers, "no worker process found"
    proc.terminate()
    proc.wait(timeout=30)
    deadline = time.monotonic() + 15
    try:
        while any(_alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not any(_alive(w) for w in workers), "the sweep's workers outlived it"
    finally:  # a failing run must not leave them behind
        for w in workers:
            if _alive(w):
                os.kill(w, signal.SIGKILL)


def test_keep_freed_memory_takes_effect_under_glibc():
    """The examples' mallopt call (runs.keep_freed_memory) works where glibc is the C library."""
    assert keep_freed_memory() is (platform.libc_ver()[0] == "glibc")


def test_a_boolean_config_flag_reads_true_and_false_and_rejects_anything_else(capsys):
    from dove_ref.runs import build_parser, config_from_args

    parser = build_parser(TASKS["sparse_mountain_car"])
    for text, value in (("true", True), ("False", False)):
        args = parser.parse_args(["--clip_rollout_states", text])
        assert config_from_args(TASKS["sparse_mountain_car"], args).clip_rollout_states is value
    with pytest.raises(SystemExit):
        parser.parse_args(["--clip_rollout_states", "yes"])
    assert "expected true or false, got 'yes'" in capsys.readouterr().err


@pytest.mark.parametrize("name", sorted(TASKS))
def test_every_run_script_prints_its_help_with_every_config_field(name, capsys):
    """--help formats each Config field's docstring (a '%' in one once broke argparse's formatting)."""
    from dove_ref.runs import build_parser

    with pytest.raises(SystemExit) as exit_info:
        build_parser(TASKS[name]).parse_args(["--help"])
    out = capsys.readouterr().out
    assert exit_info.value.code == 0
    assert "--perturb_cap" in out and "90% of the initial conditions" in " ".join(out.split())


def test_sweep_set_values_are_read_as_the_run_scripts_flags_and_checked_before_any_run(capsys, tmp_path):
    from dove_ref.sweep import main, parse_overrides

    task = TASKS["sparse_mountain_car"]
    assert parse_overrides(task, ["value_hidden=128", "policy_hidden=32,16", "beta=4", "B=50",
                                  "clip_rollout_states=true"]) == {
        "value_hidden": (128,), "policy_hidden": (32, 16), "beta": 4.0, "B": 50, "clip_rollout_states": True}
    for item, message in (("bogus=1", "with a Config field, got 'bogus=1'"), ("beta", "got 'beta'"),
                          ("beta=-1", "Config.beta"), ("clip_rollout_states=yes", "expected true or false")):
        with pytest.raises(SystemExit):
            main(["sparse_mountain_car", "--set", item, "--out", str(tmp_path)])
        assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []  # nothing ran


def test_the_sweep_command_prints_a_table_per_metric_and_names_a_wrong_one(capsys, tmp_path):
    from dove_ref.sweep import main

    argv = ["sparse_pendulum", "--variants", "dve", "--seeds", "0", "--episodes", "1", "--workers", "1",
            "--out", str(tmp_path), "--set", *(f"{k}={','.join(map(str, v)) if isinstance(v, tuple) else v}"
                                                for k, v in TINY.items())]
    main([*argv, "--metric", "return", "sigma"])
    out = capsys.readouterr().out
    assert "| variant | seed | first reward episode | return per episode |" in out
    assert "| sigma per episode |" in out and "\n| dve | 0 | " in out
    with pytest.raises(SystemExit):  # after the (skipped, finished) run: nothing is lost
        main([*argv, "--metric", "sigmaa"])
    assert "metric 'sigmaa' is not in the records" in capsys.readouterr().err


def test_a_diverging_run_stops_with_its_message_and_a_sweep_goes_on(tmp_path):
    """Config.divergence_factor tiny: the first policy step's J is past the bound. The run directory
    keeps a summary that says why (finished: run again, it would diverge again); the example's command
    line exits with the message; a sweep records the stop and tabulates the run."""
    from dove_ref.runs import main

    task = tiny_task()
    summary = run(task, dataclasses.replace(task.config, divergence_factor=1e-12), tmp_path / "run", quiet=True)
    assert summary["episodes"] == 0 and summary["finished"]
    assert summary["stopped"].startswith("policy objective J (eq. 5) = ")
    assert json.loads((tmp_path / "run" / "summary.json").read_text()) == summary
    with pytest.raises(SystemExit, match=r"^# stopped: policy objective J \(eq. 5\)"):
        main(task, ["--divergence_factor", "1e-12", "--out", str(tmp_path / "cli"), "--quiet"])
    summaries = sweep("sparse_pendulum", ["dve"], [0], tmp_path / "sweep", workers=1,
                      overrides={"K": 2, **TINY, "divergence_factor": 1e-12})
    assert summaries[0]["finished"] and summaries[0]["stopped"].startswith("policy objective J (eq. 5) = ")
    assert "| dve | 0 | - |  (stopped: diverged) |" in table(tmp_path / "sweep", summaries, "return")


def test_elementwise_threads_give_the_same_run_bit_for_bit(tmp_path, capsys):
    """--elementwise-threads shares the blocks of mlp's elementwise work (dove_ref.blocks): here the
    model's hidden layer (M, 64, 256) is several blocks, so the threads take part."""
    from dove_ref import blocks
    from dove_ref.runs import main
    from tests.builders import elementwise_threads

    task = tiny_task()
    argv = ["--episodes", "2", "--model_hidden", "256", "--batch_size", "64", "--quiet"]
    with elementwise_threads(1):  # main sets the count for the process; this puts it back
        for n in (1, 2):
            main(task, [*argv, "--elementwise-threads", str(n), "--out", str(tmp_path / f"threads{n}")])
            assert blocks.threads() == n
        with pytest.raises(SystemExit):
            main(task, [*argv, "--elementwise-threads", "0"])
        assert "expected an integer >= 1, got '0'" in capsys.readouterr().err
    assert without_time(records(tmp_path / "threads1")) == without_time(records(tmp_path / "threads2"))

"""How a run stops: divergence, an env failing mid-run, running out of memory, a missing package and Ctrl-C end the
run script (and a sweep) with a message that says how to go on, not a traceback."""

import dataclasses
import json
import re
import signal

import pytest

from dove_ref import DOVE, Config
from dove_ref.plots import table, variant_table
from dove_ref.runs import main, run
from dove_ref.sweep import main as sweep_main
from dove_ref.sweep import sweep
from dove_ref.tasks import TASKS, get_task
from tests.run_helpers import TINY, records, tiny_argv, tiny_task


def test_a_diverging_run_stops_with_its_message_and_a_sweep_goes_on(tmp_path):
    """Config.divergence_factor tiny: the first policy step's J is past the bound. The run directory
    keeps a summary that says why (finished: run again, it would diverge again); the example's command
    line exits with the message; a sweep records the stop and tabulates the run."""
    task = tiny_task()
    summary = run(task, dataclasses.replace(task.config, divergence_factor=1e-12), tmp_path / "run", quiet=True)
    assert summary["episodes"] == 0 and summary["finished"]
    assert summary["stopped"].startswith("policy objective J (eq. 6) = ")
    assert json.loads((tmp_path / "run" / "summary.json").read_text()) == summary
    with pytest.raises(SystemExit, match=r"^# stopped: policy objective J \(eq. 6\)"):
        main(task, ["--divergence_factor", "1e-12", "--out", str(tmp_path / "cli"), "--quiet"])
    summaries = sweep("sparse_pendulum", ["dve"], [0], tmp_path / "sweep", workers=1,
                      overrides={"K": 2, **TINY, "divergence_factor": 1e-12})
    assert summaries[0]["finished"] and summaries[0]["stopped"].startswith("policy objective J (eq. 6) = ")
    assert "| dve | 0 | - | (stopped: diverged) | - |" in table(tmp_path / "sweep", summaries, "return")
    assert variant_table(tmp_path / "sweep", summaries, "return").endswith("| dve | 1 | - | - | - |")


def test_an_env_that_fails_mid_run_stops_the_run_script_and_the_sweep_with_its_message(tmp_path, capsys):
    # they ended in a traceback (the sweep's in three chained ones) that a user had to read for the message
    from tests.bad_env import ENV_ID

    task = dataclasses.replace(get_task(ENV_ID), config=Config(K=3, **TINY))
    with pytest.raises(SystemExit) as stopped:
        main(task, ["--out", str(tmp_path / "run"), "--quiet"])
    lines = str(stopped.value.code).splitlines()
    assert lines[0] == "# failed: episode 2, step 1: env.step: reward: expected finite values, found 1 NaN/inf " \
        "(first at index (): nan)"
    assert lines[1] == "# stopped: once the env is mended, the same command with --resume runs the failed episode " \
        "again (--overwrite if the first)"
    assert [r["episode"] for r in records(tmp_path / "run")] == [1]
    with pytest.raises(SystemExit) as failed:
        sweep_main([ENV_ID, "--variants", "dve", "--seeds", "0", "--episodes", "2", "--workers", "1",
                    "--out", str(tmp_path / "sweep"), "--set",
                    *(f"{k}={','.join(map(str, v)) if isinstance(v, tuple) else v}" for k, v in TINY.items())])
    assert str(failed.value.code).startswith(f"# failed: dve seed 0 ({tmp_path / 'sweep' / 'dve-seed0'}): "
                                             "episode 2, step 1: env.step: reward: expected finite values")


def test_a_run_out_of_memory_stops_with_numpys_message_and_names_the_run_in_a_sweep(tmp_path, monkeypatch):
    # a size too large for the machine (--batch_size 100000000000) ended in a traceback; here improve stands in for it
    from dove_ref import workers

    def too_large(self, on_progress=None):
        raise MemoryError("Unable to allocate 745. GiB for an array with shape (100000000000,) and data type int64")

    monkeypatch.setattr(DOVE, "improve", too_large)
    with pytest.raises(SystemExit) as stopped:
        main(tiny_task(), ["--out", str(tmp_path / "run"), "--quiet"])
    assert str(stopped.value.code).startswith("# failed: out of memory: Unable to allocate 745. GiB for an array")
    assert str(stopped.value.code).endswith("\n# stopped: the same sizes run out again; smaller ones need --overwrite")
    with pytest.raises(MemoryError, match=rf"^dve seed 0 \({re.escape(str(tmp_path / 'sweep'))}\): Unable to allocate"):
        workers.run_one("sparse_pendulum", "dve", 0, {"K": 1, **TINY}, str(tmp_path / "sweep"))


def test_an_env_whose_package_is_missing_and_a_variant_contradicted_are_argparse_errors(tmp_path, monkeypatch,
                                                                                         capsys):
    import gymnasium

    with pytest.raises(SystemExit):
        main(tiny_task(), [*tiny_argv(tmp_path / "M1"), "--variant", "dove", "--M", "1"])
    assert "M=1: not a dove run (dove: beta > 0, M > 1;" in capsys.readouterr().err

    def missing(entry_point):  # as gymnasium's MuJoCo module raises on import without mujoco
        raise gymnasium.error.DependencyNotInstalled("No module named 'mujoco'")

    monkeypatch.setattr(gymnasium.envs.registration, "load_env_creator", missing)
    with pytest.raises(SystemExit):
        main(tiny_task(), tiny_argv(tmp_path / "env"))
    err = capsys.readouterr().err
    assert "needs a package that is not installed: No module named 'mujoco'" in err
    assert 'pip install -e ".[mujoco]"' in err
    assert not (tmp_path / "M1").exists() and not (tmp_path / "env").exists()


def test_a_mujoco_task_without_mujoco_is_an_argparse_error(tmp_path, capsys):
    import importlib.util

    if importlib.util.find_spec("mujoco") is not None:
        pytest.skip("mujoco is installed")
    with pytest.raises(SystemExit):
        main(TASKS["reacher_mujoco"], ["--out", str(tmp_path / "reacher")])
    err = capsys.readouterr().err  # the project's install command alone (gymnasium's was beside it)
    assert 'Reacher-v5 needs a package that is not installed: MuJoCo is not installed; for MuJoCo\'s envs: pip ' \
        'install -e ".[mujoco]"' in err and "gymnasium[mujoco]" not in err
    assert not (tmp_path / "reacher").exists()


def test_ctrl_c_says_how_to_go_on_resume_after_a_finished_episode_else_overwrite(tmp_path, monkeypatch, capsys):
    import dove_ref.runs as runs_module

    def interrupted(*_, **__):
        raise KeyboardInterrupt

    handler = signal.getsignal(signal.SIGINT)  # main ignores SIGINT while it exits: give it back to pytest
    try:
        for finished in (0, 1):
            out = tmp_path / f"finished{finished}"
            if finished:
                main(tiny_task(), tiny_argv(out))
            monkeypatch.setattr(runs_module, "run", interrupted)
            with pytest.raises(SystemExit) as stop:
                main(tiny_task(), [*tiny_argv(out, episodes=2), *(["--resume"] if finished else [])])
            monkeypatch.undo()
            assert stop.value.code == 130
            err = capsys.readouterr().err.strip()
            assert err == (f"# interrupted: {out} keeps the episodes the run finished; the same command with --resume "
                           "continues it" if finished else "# interrupted before the run saved a checkpoint: the same "
                           f"command with --overwrite starts it in {out} again")
    finally:
        signal.signal(signal.SIGINT, handler)

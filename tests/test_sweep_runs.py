"""A sweep's runs: the same numbers as runs started alone (in local workers or on a local Ray instance), and what
a sweep does with the run directories it finds: skips, continues, resumes, starts over or refuses them."""

import dataclasses
import json
import os
import time
from pathlib import Path

import numpy as np
import pytest

from dove_ref import Config
from dove_ref.plots import table, variant_table
from dove_ref.run_files import read_config, write_json
from dove_ref.runs import run
from dove_ref.sweep import main, plan, run_config, sweep
from dove_ref.tasks import TASKS
from dove_ref.workers import THREAD_VARS, run_local
from tests.run_helpers import SET, TINY, records, without_time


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


def test_a_local_sweep_gives_its_workers_one_blas_thread_unless_the_environment_sets_it(tmp_path, monkeypatch):
    """The workers inherit the sweep's environment; a run that fails at once (no such task) still spawned one."""
    for name in THREAD_VARS:
        monkeypatch.setenv(name, "placeholder")  # so that the test's end restores the environment as it was
        monkeypatch.delenv(name)
    monkeypatch.setenv("MKL_NUM_THREADS", "3")
    with pytest.raises(ValueError, match="no_such_task"):
        list(run_local([("no_such_task", "dve", 0, {}, str(tmp_path / "run"))], 1))
    assert [os.environ.get(name) for name in THREAD_VARS] == ["1", "1", "3"]

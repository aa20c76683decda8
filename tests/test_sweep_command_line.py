"""The sweep's command line: --set, the list flags, --out, --metric, --ray and --plot are checked, and foreign
files where it keeps its runs named, before any worker starts."""

import re
import sys
from pathlib import Path

import pytest

from dove_ref.sweep import check_variants, main, parse_overrides
from dove_ref.tasks import TASKS
from tests.run_helpers import SET


def small(out: Path, *flags: str) -> list[str]:
    """A sweep command of one tiny dve run of one episode into `out`, then `flags`; a --variants, --seeds or
    --episodes among them replaces the command's own (a list flag may be given once)."""
    own = [*(["--variants", "dve"] if "--variants" not in flags else []),
           *(["--seeds", "0"] if "--seeds" not in flags else []),
           *(["--episodes", "1"] if "--episodes" not in flags else [])]
    return ["sparse_pendulum", *own, "--workers", "1", "--out", str(out), *SET, *flags]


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


def test_a_wrong_metric_or_a_missing_ray_stops_the_sweep_before_any_run(tmp_path, monkeypatch, capsys):
    with pytest.raises(SystemExit):
        main(small(tmp_path, "--metric", "return", "mean_x_velocity"))  # the hopper's, not the pendulum's
    assert "--metric mean_x_velocity: not a key of sparse_pendulum's records" in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    with pytest.raises(SystemExit):
        main(small(tmp_path, "--ray", "local"))
    assert '--ray needs ray: pip install -e ".[ray]"' in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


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
    (["--episodes", "1", "--episodes", "2"], "--episodes given twice"),  # and the other flags of one value
    (["--workers", "1", "--workers", "2"], "--workers given twice"),
    (["--seed", "0"], "unrecognized arguments: --seed 0"),  # an abbreviation of --seeds
])
def test_a_flag_given_twice_or_cut_short_is_refused_not_cut_to_its_last_use(flags, message, tmp_path, capsys):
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


def test_parse_overrides_checks_the_values_against_the_config():
    with pytest.raises(ValueError, match=r"Config\.gamma"):
        parse_overrides(TASKS["sparse_pendulum"], ["gamma=2"])


def test_a_sweep_of_an_env_id_defaults_to_one_directory_named_for_it(tmp_path, monkeypatch, capsys):
    """runs/sweep-dove_envs-SparsePendulum-v0, not the env id's '/' as a subdirectory (a file there makes the
    sweep name the directory it would make)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "runs").mkdir()
    (tmp_path / "runs" / "sweep-dove_envs-SparsePendulum-v0").write_text("a file")
    with pytest.raises(SystemExit) as refused:
        main(["dove_envs/SparsePendulum-v0", "--variants", "dve", "--seeds", "0", "--episodes", "1",
                    "--workers", "1", *SET])
    assert refused.value.code == 2
    assert "runs/sweep-dove_envs-SparsePendulum-v0: cannot make this directory" in capsys.readouterr().err


def test_a_sweep_refuses_a_checkpoint_it_cannot_restore_before_any_worker_starts(tmp_path, monkeypatch, capsys):
    """A run to resume whose header reads but whose arrays are not the agent's: it was a worker's traceback."""
    from dove_ref import sweep as sweep_module
    from dove_ref.oracle_files import load_npz, save_npz

    main(small(tmp_path))
    path = tmp_path / "dve-seed0" / "checkpoint.npz"
    save_npz(path, {k: v for k, v in load_npz(path).items() if k != "policy/W0"})
    monkeypatch.setattr(sweep_module, "run_jobs", lambda *args: pytest.fail("a worker started"))
    with pytest.raises(SystemExit) as refused:
        main(small(tmp_path, "--episodes", "2"))
    assert refused.value.code == 2
    assert f"{path}: checkpoint: no array 'policy/W0'" in capsys.readouterr().err

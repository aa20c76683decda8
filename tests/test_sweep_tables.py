"""A sweep's tables and learning curves: per run and per variant, for a task with or without a goal, with runs
that stopped or are shorter, and the summary.json they are drawn from."""

import json
from pathlib import Path

import pytest

from dove_ref.agent import record_keys
from dove_ref.plots import table, variant_table
from dove_ref.run_files import write_json
from dove_ref.sweep import main, sweep
from dove_ref.tasks import TASKS
from tests.run_helpers import SET, TINY, records


def test_the_sweep_command_prints_a_table_per_metric_and_names_a_wrong_one(capsys, tmp_path):
    argv = ["sparse_pendulum", "--variants", "dve", "--seeds", "0", "--episodes", "1", "--workers", "1",
            "--out", str(tmp_path), "--set", *(f"{k}={','.join(map(str, v)) if isinstance(v, tuple) else v}"
                                                for k, v in TINY.items())]
    main([*argv, "--metric", "return", "sigma"])
    out = capsys.readouterr().out
    assert "| variant | seed | first reward episode | return per episode |" in out
    assert "| sigma per episode |" in out and "\n| dve | 0 | " in out
    assert "| variant | runs | sigma, mean of the last episode over the runs | lowest | highest |" in out
    assert set(records(tmp_path / "dve-seed0")[0]) == set(record_keys(TASKS["sparse_pendulum"].info_keys))
    with pytest.raises(SystemExit):
        main([*argv, "--metric", "sigmaa"])
    assert "--metric sigmaa: not a key of sparse_pendulum's records; expected one of episode, return," in (
        capsys.readouterr().err)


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


def test_a_later_sweep_command_removes_the_curves_of_an_earlier_one(tmp_path):
    """The curves cover the latest command's runs: without --plot to draw them again, an earlier command's go."""
    sweep("sparse_pendulum", ["dve"], [0], tmp_path, overrides={"K": 1, **TINY}, workers=1)
    for name in ("learning_curves_return.png", "learning_curves_goal_steps.png", "mine.png"):  # as plot_sweep's
        (tmp_path / name).write_bytes(b"an earlier command's curves")
    sweep("sparse_pendulum", ["dve"], [0], tmp_path, overrides={"K": 1, **TINY}, workers=1)  # skips the finished run
    assert sorted(p.name for p in tmp_path.glob("*.png")) == ["mine.png"]


def test_the_plot_command_refuses_a_metric_flag_given_twice(tmp_path, capsys):
    from dove_ref import plots

    with pytest.raises(SystemExit):  # argparse kept the last: goal_steps alone
        plots.main(["--sweep", str(tmp_path), "--metric", "return", "--metric", "goal_steps"])
    assert "--metric given twice; give all its values after one --metric" in capsys.readouterr().err


def test_a_table_of_a_task_without_a_goal_has_no_reward_column(tmp_path):
    summaries = sweep("sparse_pendulum", ["dve"], [0], tmp_path, overrides={"K": 1, **TINY}, workers=1)
    header, rule, row = table(tmp_path, summaries, "return", goal=False).splitlines()
    assert header == "| variant | seed | return per episode | mean, last 1 | seconds |" and rule.count("|") == 6
    assert row.count("|") == 6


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
    assert "| mean, last 3 |" in rows[0]


def test_the_tables_of_runs_shorter_than_last_say_how_many_episodes_they_average(tmp_path):
    """A sweep of 2 episodes: its header said 'mean, last 3'."""
    summaries = fake_sweep(tmp_path, {("dve", 0): [1.0, 2.0], ("dve", 1): [10.0]})
    header, _, *rows = table(tmp_path, summaries, "return", goal=False).splitlines()
    assert header == "| variant | seed | return per episode | mean, last 2 | seconds |"
    assert rows == ["| dve | 0 | 1 2 | 1.5 | 1 |", "| dve | 1 | 10 | 10 | 1 |"]
    assert variant_table(tmp_path, summaries, "return").splitlines()[0] == (
        "| variant | runs | return, mean of the last 2 episodes over the runs | lowest | highest |")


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

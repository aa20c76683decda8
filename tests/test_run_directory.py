"""A run's directory: the documented files, the figures --plot draws into it, and the directories a run refuses
or replaces (--overwrite, an --out that cannot be made, a file named maps)."""

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from dove_ref import Config
from dove_ref.run_files import config_differences, read_config, read_records
from dove_ref.runs import main, run
from dove_ref.tasks import TASKS, get_task
from tests.run_helpers import TINY, records, tiny_argv, tiny_task


def test_run_directory_holds_the_documented_files(tmp_path):
    task = tiny_task()
    summary = run(task, task.config, tmp_path, quiet=True)
    assert read_config(tmp_path) == task.config
    rows = records(tmp_path)
    assert [r["episode"] for r in rows] == [1, 2, 3]
    for key in ("return", "goal_steps", "seconds", "model_loss", "value_loss", "J", "sigma", "explained_variance",
                "s0_at_bounds", "value_loop_gain"):
        assert all(np.isfinite(r[key]) for r in rows), key
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert saved == summary and saved["returns"] == [r["return"] for r in rows]
    assert saved["first_reward_episode"] is None and saved["finished"]
    assert sorted(p.name for p in (tmp_path / "maps").iterdir()) == [f"ep00{i}.npz" for i in range(4)]


def test_a_fresh_run_refuses_a_directory_with_a_run_and_overwrite_replaces_that_run_only(tmp_path, capsys):
    """Stale maps of an earlier, longer run would be drawn by --plot as the new run's (plot_run takes the last)."""
    task = tiny_task()
    run(task, dataclasses.replace(task.config, K=2), tmp_path, quiet=True)
    (tmp_path / "notes.txt").write_text("mine")
    for figure in ("learning_curve.png", "fig1_value.png"):  # as plots.plot_run names them
        (tmp_path / figure).write_bytes(b"an old run's figure")
    with pytest.raises(SystemExit):
        main(task, [*tiny_argv(tmp_path), "--seed", "7"])
    assert f"{tmp_path} already holds a run" in capsys.readouterr().err and len(records(tmp_path)) == 2
    with pytest.raises(ValueError, match="pass --resume to continue it, --overwrite to replace it"):
        run(task, dataclasses.replace(task.config, K=1, seed=7), tmp_path, quiet=True)
    main(task, [*tiny_argv(tmp_path), "--seed", "7", "--overwrite"])
    assert [r["episode"] for r in records(tmp_path)] == [1] and read_config(tmp_path).seed == 7
    assert sorted(p.name for p in (tmp_path / "maps").iterdir()) == ["ep000.npz", "ep001.npz"]
    assert not (tmp_path / "learning_curve.png").exists() and not (tmp_path / "fig1_value.png").exists()
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_an_out_that_cannot_be_made_is_an_error_before_any_training(tmp_path, capsys):
    """A file where a directory must go: the script and `run` name the directory and the reason."""
    (tmp_path / "file").write_text("not a directory")
    out = tmp_path / "file" / "run"
    with pytest.raises(SystemExit):
        main(tiny_task(), tiny_argv(out))
    assert f"{out}: cannot make this directory (Not a directory)" in capsys.readouterr().err
    with pytest.raises(ValueError, match="cannot make this directory"):
        run(tiny_task(), tiny_task().config, out, quiet=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


@pytest.mark.parametrize("out", ["", " "])
def test_an_empty_out_is_a_usage_error_not_the_current_directory(out, tmp_path, monkeypatch, capsys):
    # Path("") is "."; run from the repository, it wrote the run's files into the repository's root
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as refused:
        main(tiny_task(), ["--out", out, "--quiet"])
    assert refused.value.code == 2 and list(tmp_path.iterdir()) == []
    assert f"--out: expected a directory, got {out!r} (give '.' for the current one)" in capsys.readouterr().err


def test_a_file_named_maps_in_the_run_directory_is_refused_before_any_training(tmp_path, capsys):
    (tmp_path / "maps").write_text("mine")
    with pytest.raises(SystemExit):
        main(tiny_task(), tiny_argv(tmp_path))
    assert f"{tmp_path / 'maps'}: a file where a run keeps its maps directory" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["maps"]


def test_read_records_reads_a_whole_last_line_without_its_newline(tmp_path):
    """A file written by other means may end without a newline; only a line cut off is left out."""
    (tmp_path / "metrics.jsonl").write_text('{"episode": 1}\n{"episode": 2}')
    assert read_records(tmp_path) == [{"episode": 1}, {"episode": 2}]
    (tmp_path / "metrics.jsonl").write_text('{"episode": 1}\n{"epis')
    assert read_records(tmp_path) == [{"episode": 1}]


def test_plot_without_matplotlib_fails_before_any_training(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib raises ImportError
    with pytest.raises(SystemExit):
        main(tiny_task(), [*tiny_argv(tmp_path / "run"), "--plot"])
    assert 'figures need matplotlib: pip install -e ".[plot]"' in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_plot_draws_the_maps_and_the_learning_curve(tmp_path):
    """Skipped without matplotlib (the `plot` extra, which CI does not install)."""
    pytest.importorskip("matplotlib")
    main(tiny_task(), [*tiny_argv(tmp_path), "--plot"])
    for name in ("fig1_reward", "fig1_value", "fig1_policy", "learning_curve"):
        assert (tmp_path / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name


def test_the_maps_name_the_run_label_their_colour_bars_and_share_scales_where_compared(tmp_path, monkeypatch):
    """D and E (before and after the first reward) share each map's colour scale, so that a drop in sigma shows as
    one; the policy's scale is the action's range. Skipped without matplotlib."""
    pytest.importorskip("matplotlib")
    from matplotlib.figure import Figure

    from dove_ref.oracle_files import load_npz
    from dove_ref.plots import plot_run

    main(tiny_task(), tiny_argv(tmp_path, episodes=2))
    lines = (tmp_path / "metrics.jsonl").read_text().splitlines()
    found = {**json.loads(lines[1]), "goal_steps": 1}  # as if episode 2 had found the reward
    (tmp_path / "metrics.jsonl").write_text("\n".join([lines[0], json.dumps(found)]) + "\n")
    drawn = {}
    monkeypatch.setattr(Figure, "savefig", lambda fig, path, **_: drawn.update({Path(path).name: fig}))
    plot_run(tmp_path)
    panels = {name: [(ax.get_title(), ax.collections[0]) for ax in fig.axes if ax.collections and ax.get_title()]
              for name, fig in drawn.items() if name.startswith("fig1_")}
    assert sorted(panels) == ["fig1_after_first_reward.png", "fig1_before_first_reward.png", "fig1_policy.png",
                              "fig1_reward.png", "fig1_value.png"]
    for name, fig in drawn.items():
        assert "sparse_pendulum dove seed 0" in fig._suptitle.get_text(), name
        bars = [ax.get_ylabel() for ax in fig.axes if not ax.get_title()]  # colour bars have no title
        assert name == "learning_curve.png" or (bars and all(bars)), name
    before, after = (load_npz(tmp_path / "maps" / f"ep00{ep}.npz") for ep in (1, 2))
    for i, key in enumerate(("value", "return_std")):
        shared = (min(before[key].min(), after[key].min()), max(before[key].max(), after[key].max()))
        for name in ("fig1_before_first_reward.png", "fig1_after_first_reward.png"):
            assert panels[name][i][1].get_clim() == shared, (name, key)
    from dove_envs.sparse_pendulum import GOAL_ANGLE

    for name, fig in drawn.items():  # the goal's edges, |theta| = 15 degrees, on every map
        for ax in (ax for ax in fig.axes if ax.collections and ax.get_title() and name != "learning_curve.png"):
            assert sorted(line.get_xdata()[0] for line in ax.lines) == [-GOAL_ANGLE, GOAL_ANGLE], name
    [(policy_title, policy)] = panels["fig1_policy.png"]
    assert policy_title == "policy pi(s)" and policy.get_clim() == (-2.0, 2.0) and policy.get_cmap().name == "coolwarm"
    [(value_title, _), _] = panels["fig1_value.png"]
    assert value_title == "optimistic value V(s)"
    main(tiny_task(), [*tiny_argv(tmp_path / "dve"), "--variant", "dve"])
    plot_run(tmp_path / "dve")
    value_axes = next(ax for ax in drawn["fig1_value.png"].axes if ax.collections and ax.get_title())
    assert value_axes.get_title() == "value V(s), beta = 0 (not optimistic)"


def test_the_learning_curve_sets_the_return_beside_goal_steps_or_else_an_info_mean(tmp_path, monkeypatch):
    """The second panel is the goal steps of a task with a goal, the hopper's mean_x_velocity, or none for an env id
    without either. Skipped without matplotlib."""
    pytest.importorskip("matplotlib")
    from matplotlib.figure import Figure

    drawn = []  # each figure's y labels, in the order they are saved
    monkeypatch.setattr(Figure, "savefig", lambda fig, *_, **__: drawn.append([a.get_ylabel() for a in fig.axes]))
    hopper = dataclasses.replace(TASKS["hopper"], config=Config(K=1, N=5, **TINY))
    env_id = dataclasses.replace(get_task("Pendulum-v1"), config=Config(K=1, **TINY))
    runs = ((tiny_task(), "pendulum"), (hopper, "hopper"), (env_id, "env_id"))
    for task, name in runs:
        main(task, [*tiny_argv(tmp_path / name), "--plot"])
        assert json.loads((tmp_path / name / "summary.json").read_text())["goal"] is task.goal
    learning = [labels for labels in drawn if labels[0] == "episodic return"]  # plots.METRIC_LABELS's
    assert learning == [["episodic return", "steps in goal region"],
                        ["episodic return", "forward velocity (m/s), episode mean"], ["episodic return"]]


def test_a_resumed_run_removes_the_figures_of_its_earlier_episodes(tmp_path):
    """Figures drawn after episode 1 would pass for the run's after episode 2; --plot draws them again."""
    task = tiny_task()
    run(task, dataclasses.replace(task.config, K=1), tmp_path, quiet=True)
    for figure in ("learning_curve.png", "fig1_value.png", "mine.png"):  # the first two as plots.plot_run names them
        (tmp_path / figure).write_bytes(b"drawn after episode 1")
    run(task, dataclasses.replace(task.config, K=1), tmp_path, resume=True, quiet=True)  # no episode to add
    assert sorted(p.name for p in tmp_path.glob("*.png")) == ["fig1_value.png", "learning_curve.png", "mine.png"]
    run(task, dataclasses.replace(task.config, K=2), tmp_path, resume=True, quiet=True)
    assert sorted(p.name for p in tmp_path.glob("*.png")) == ["mine.png"]


def test_plotting_a_run_without_a_finished_episode_is_an_error_not_empty_axes(tmp_path, capsys):
    from dove_ref import plots

    (tmp_path / "metrics.jsonl").write_text("")  # a run interrupted in its first episode
    with pytest.raises(SystemExit):
        plots.main([str(tmp_path)])
    assert f"{tmp_path}: no finished episode yet, nothing to draw" in capsys.readouterr().err
    assert list(tmp_path.glob("*.png")) == []


def test_figure_1_draws_the_last_episodes_maps_by_number_not_by_name(tmp_path, monkeypatch):
    """By name, ep1000.npz comes before ep101.npz: a run of 1,000 episodes drew episode 999's maps as its last."""
    from dove_ref import plots
    from dove_ref.oracle_files import save_npz

    (tmp_path / "maps").mkdir()
    (tmp_path / "metrics.jsonl").write_text('{"episode": 1, "return": 0.0, "goal_steps": 0}\n')
    for episode in (101, 999, 1000):
        save_npz(tmp_path / "maps" / f"ep{episode:03d}.npz", {"episode": np.array(episode)})
    drawn = []
    monkeypatch.setattr(plots, "plot_learning", lambda *_, **__: tmp_path / "learning_curve.png")
    monkeypatch.setattr(plots, "_map_panels", lambda maps, keys, title, path, *_: drawn.append(
        (int(maps["episode"]), title)) or path)
    plots.plot_run(tmp_path)
    assert len(drawn) == 3 and all(ep == 1000 and "after episode 1000\n" in title for ep, title in drawn)


def _other_value(value: object) -> object:
    """A valid value other than a field's `value` (Config checks it)."""
    if value is None:
        return 10
    if isinstance(value, bool):
        return not value
    if isinstance(value, tuple):
        return (*value, 4)
    if isinstance(value, str):
        return "relu" if value != "relu" else "tanh"
    if isinstance(value, int):
        return value + 1
    return 0.5 if value in (0.0, 1.0, float("inf")) else value / 2


def test_config_differences_names_every_field_but_k():
    base = Config()
    for field in dataclasses.fields(Config):
        other = dataclasses.replace(base, **{field.name: _other_value(getattr(base, field.name))})
        expected = [] if field.name == "K" else [
            f"{field.name}: {getattr(base, field.name)!r} in the run, {getattr(other, field.name)!r} given"]
        assert config_differences(base, other) == expected, field.name


def test_overwrite_removes_every_map_of_the_earlier_run(tmp_path):
    """An earlier run's maps/ep010.npz beside a new run's ep001 would be drawn as the new run's last (plot_run)."""
    task = tiny_task()
    run(task, dataclasses.replace(task.config, K=1), tmp_path, quiet=True)
    for episode in (10, 123, 1000):  # as a longer earlier run left them
        (tmp_path / "maps" / f"ep{episode:03d}.npz").write_bytes((tmp_path / "maps" / "ep001.npz").read_bytes())
    main(task, [*tiny_argv(tmp_path), "--overwrite"])
    assert sorted(p.name for p in (tmp_path / "maps").iterdir()) == ["ep000.npz", "ep001.npz"]

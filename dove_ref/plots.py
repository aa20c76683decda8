"""Figures and tables: the panels of the paper's Figure 1 for a run, and Figure 2-style learning curves
and Markdown tables for a sweep.

matplotlib is an optional extra (`pip install -e ".[plot]"`), imported only when a figure is drawn.

    python -m dove_ref.plots runs/sparse_pendulum-dove-seed0      # figures of one run
    python -m dove_ref.plots --sweep runs/sweep-sparse_pendulum   # learning curves of a sweep

A sweep's curves are those of the runs its summary.json lists: the runs of the latest sweep command in
that directory, the same runs as its tables (`table`, `variant_table`, which need no matplotlib).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from dove_ref.flags import Once
from dove_ref.oracle_files import load_npz
from dove_ref.run_files import (
    first_reward_episode,
    is_sweep_dir,
    read_config,
    read_json,
    read_records,
    read_summary,
    run_metric,
    sweep_run_dir,
)

MAP_TITLES = {
    "reward_mean": "learned reward r(s, pi(s)), particles' mean",
    "reward_std": "learned reward r(s, pi(s)), particles' std",
    "value": "optimistic value V(s)",
    "return_std": "return std sigma(s), eq. (4)",
    "action": "policy pi(s)",
    "ucb": "UCB return mu + beta sigma, eq. (5)",
}
COLORBAR_LABELS = {
    "reward_mean": "reward per step",
    "reward_std": "reward per step",
    "value": "discounted return",
    "return_std": "discounted return",
    "action": "action (first dimension)",
    "ucb": "discounted return",
}
METRIC_LABELS = {
    "return": "episodic return",
    "goal_steps": "steps in goal region",
    "mean_x_velocity": "forward velocity (m/s), episode mean",
    "mean_healthy": "fraction of steps healthy",
    "sigma": "return std sigma, episode mean",
}
"""Axis labels of the records' keys; any other key is its own label."""


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as err:
        raise ImportError('figures need matplotlib: pip install -e ".[plot]"') from err
    return plt


def require_matplotlib() -> None:
    """ImportError (with the install command) unless figures can be drawn: checked before a run with
    --plot starts training, not after it."""
    _pyplot()


def _map_panels(maps: dict[str, np.ndarray], keys: list[str], title: str, path: Path,
                titles: dict[str, str] | None = None, limits: dict[str, tuple[float, float]] | None = None) -> Path:
    """One panel per key; `limits` fixes a key's colour scale (two figures meant to be compared share it).
    The policy's scale is the action's range, centred, and the goal region's edges are red dashed lines, where
    the maps hold them (maps of older runs do not)."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(keys), figsize=(4.2 * len(keys), 3.6), squeeze=False)
    for ax, key in zip(axes[0], keys):
        (vmin, vmax), cmap = (limits or {}).get(key, (None, None)), "viridis"
        if key == "action" and "action_low" in maps:
            (vmin, vmax), cmap = (float(maps["action_low"]), float(maps["action_high"])), "coolwarm"
        # each cell centred on its grid point, as imshow's extent would not
        im = ax.pcolormesh(maps["X"], maps["Y"], maps[key], shading="nearest", cmap=cmap, vmin=vmin, vmax=vmax)
        ax.set(title={**MAP_TITLES, **(titles or {})}[key], xlabel=str(maps["x_label"]), ylabel=str(maps["y_label"]))
        for x in maps.get("goal_x", ()):  # the goal's edges, where they fall inside the plane
            if maps["X"].min() < x < maps["X"].max():
                ax.axvline(float(x), color="red", linestyle="--", linewidth=0.8)
        fig.colorbar(im, ax=ax, label=COLORBAR_LABELS[key])
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_learning(records: list[dict], path: Path, title: str, goal: bool = True) -> Path:
    """Episodic return against episodes, beside the steps in the goal region if the task has one (`goal`),
    else beside the first episode mean of an info entry (the hopper's mean_x_velocity), if the records hold one."""
    plt = _pyplot()
    episodes = [r["episode"] for r in records]
    info_means = [k for k in (records[0] if records else {}) if k.startswith("mean_")]
    second = "goal_steps" if goal else (info_means[0] if info_means else None)
    fig, axes = plt.subplots(1, 1 if second is None else 2, figsize=(4.5 if second is None else 9, 3.4),
                             squeeze=False)
    axes[0, 0].plot(episodes, [r["return"] for r in records], marker="o")
    axes[0, 0].set(xlabel="episode", ylabel=METRIC_LABELS["return"], title="sum of rewards per episode")
    if second is not None:
        axes[0, 1].plot(episodes, [r[second] for r in records], marker="o", color="tab:green")
        panel = "goal steps" if second == "goal_steps" else f"{second.removeprefix('mean_')}, episode mean"
        axes[0, 1].set(xlabel="episode", ylabel=METRIC_LABELS.get(second, second), title=panel)
    for ax in axes[0]:
        _integer_episodes(ax)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_run(run_dir: Path) -> list[Path]:
    """Figure 1's panels for one run directory; returns the files written."""
    run_dir = Path(run_dir)
    if not (run_dir / "metrics.jsonl").exists():
        hint = "; it is a sweep's: add --sweep" if is_sweep_dir(run_dir) else ""
        raise ValueError(f"{run_dir}: no metrics.jsonl; expected a run directory{hint}")
    records = read_records(run_dir)
    if not records:  # empty axes would pass for a figure of the run
        raise ValueError(f"{run_dir}: no finished episode yet, nothing to draw")
    summary = read_summary(run_dir) or {}
    goal = summary.get("goal", True)  # summaries written before the key: as then, with goal steps
    run = f"{summary['task']} {summary['variant']} seed {summary['seed']}" if summary else run_dir.name
    written = [plot_learning(records, run_dir / "learning_curve.png", run, goal)]
    # by episode number: by name, ep1000.npz would come before ep101.npz
    map_files = {int(p.stem[2:]): p for p in (run_dir / "maps").glob("ep*.npz")
                 if p.stem[2:].isascii() and p.stem[2:].isdigit()}
    if not map_files:
        return written
    config = read_config(run_dir)
    titles = {} if config is None or config.beta > 0 else {"value": "value V(s), beta = 0 (not optimistic)"}
    last = max(map_files)
    final = load_npz(map_files[last])
    for keys, name, panel in ((["reward_mean", "reward_std"], "reward", "A"), (["value", "return_std"], "value", "B"),
                              (["action"], "policy", "C")):
        written.append(_map_panels(final, keys, f"({panel}) {name} after episode {last}\n{run}",
                                   run_dir / f"fig1_{name}.png", titles))
    first = first_reward_episode(records)
    pair = [run_dir / "maps" / f"ep{ep:03d}.npz" for ep in (first - 1, first)] if first is not None else []
    if pair and all(path.exists() for path in pair):
        before, after = (load_npz(path) for path in pair)
        keys = ["value", "return_std"]
        limits = _shared_limits([before, after], keys)
        for label, maps in (("before", before), ("after", after)):
            title = (f"({'D' if label == 'before' else 'E'}) {label} episode {first}, the first with reward\n"
                     f"{run}; D and E share their colour scales")
            written.append(_map_panels(maps, keys, title, run_dir / f"fig1_{label}_first_reward.png", titles, limits))
    return written


def _shared_limits(maps: list[dict[str, np.ndarray]], keys: list[str]) -> dict[str, tuple[float, float]]:
    """Per key, the lowest and highest finite value over all the maps (a key with none is left out)."""
    limits = {}
    for key in keys:
        values = np.concatenate([m[key][np.isfinite(m[key])] for m in maps])
        if values.size:
            limits[key] = (float(values.min()), float(values.max()))
    return limits


def _integer_episodes(ax) -> None:
    """Integer episode ticks; the view of a run of one or two episodes is widened to hold two of them (matplotlib's
    own, +-0.05 around one episode, has none and falls back to ticks like 0.96)."""
    from matplotlib.ticker import MaxNLocator

    low, high = ax.get_xlim()
    if high - low < 2:
        ax.set_xlim((low + high) / 2 - 1, (low + high) / 2 + 1)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))


def sweep_summaries(sweep_dir: Path) -> list[dict]:
    """The run summaries in sweep_dir/summary.json (the latest sweep command's runs); ValueError if
    sweep_dir is not a sweep's directory or lists no run."""
    path = Path(sweep_dir) / "summary.json"
    if not path.exists():
        raise ValueError(f"{sweep_dir}: no summary.json; expected the --out directory of a sweep")
    summaries = read_json(path, "a sweep's list of run summaries")
    if not isinstance(summaries, list) or not summaries:
        raise ValueError(f"{path}: expected a sweep's list of run summaries, got "
                         f"{'a single run' if isinstance(summaries, dict) else 'no runs'} (plot a run without --sweep)")
    if not all(isinstance(s, dict) and {"variant", "seed"} <= s.keys() for s in summaries):
        raise ValueError(f"{path}: expected a sweep's list of run summaries, each with its variant and seed")
    return summaries


def plot_sweep(sweep_dir: Path, metric: str = "return") -> Path:
    """Figure 2-style curves of the runs in sweep_dir/summary.json (`sweep_summaries`): per variant, the
    mean over seeds of `metric` (a key of the runs' records, e.g. return, goal_steps, mean_x_velocity) per
    episode, +- one std."""
    sweep_dir = Path(sweep_dir)
    curves: dict[str, list[list[float]]] = {}
    summaries = sweep_summaries(sweep_dir)
    for summary in summaries:
        run_dir = sweep_run_dir(sweep_dir, summary["variant"], summary["seed"])
        curves.setdefault(summary["variant"], []).append(run_metric(run_dir, metric))
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    stopped = {v: sum(bool(s.get("stopped")) for s in summaries if s["variant"] == v) for v in curves}
    for (variant, runs), marker in zip(sorted(curves.items()), "osD^v<>"):  # markers: overlapping lines still show
        length = max(len(r) for r in runs)  # a run stopped early (diverged) leaves NaN after its last episode
        data = np.array([r + [np.nan] * (length - len(r)) for r in runs], dtype=np.float64)
        episodes = np.arange(1, length + 1)
        shorter = sum(len(r) < length for r in runs)  # stopped, or a sweep not yet finished
        notes = [f"{stopped[variant]} stopped on the divergence check"] if stopped[variant] else []
        notes += [f"{shorter} shorter, averaged while they ran"] if shorter else []
        label = f"{variant} ({len(runs)} seed{'s' if len(runs) > 1 else ''}" + "".join(f"; {n}" for n in notes) + ")"
        if length == 0:  # every run stopped in its first episode: nothing to draw, but the legend says so
            ax.plot([], [], marker=marker, label=label + ": no episode finished")
            continue
        mean, std = np.nanmean(data, axis=0), np.nanstd(data, axis=0)  # every column has a run
        (line,) = ax.plot(episodes, mean, marker=marker, markersize=3, label=label)
        ax.fill_between(episodes, mean - std, mean + std, alpha=0.25, color=line.get_color())
    task = summaries[0].get("task", sweep_dir.name)
    ax.set(xlabel="episode", ylabel=METRIC_LABELS.get(metric, metric),
           title=f"{task}: mean over seeds, shaded ± 1 std (ddof 0)")
    _integer_episodes(ax)
    ax.legend()
    fig.tight_layout()
    path = sweep_dir / f"learning_curves_{metric}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def table(out: Path, summaries: list[dict], metric: str, last: int = 3, goal: bool = True) -> str:
    """A Markdown table of a sweep's runs: per (variant, seed), the first episode with a reward (if the
    task has a goal, `goal`), `metric` (a key of the runs' records) in every episode, its mean over the last
    `last` episodes (or as many as the longest run has), and seconds. A run stopped by a DivergenceError says
    so after its last episode."""
    runs, last = _runs_metric(out, summaries, metric, last)
    first_column = " first reward episode |" if goal else ""
    header = f"| variant | seed |{first_column} {metric} per episode | mean, last {last} | seconds |"
    rows = [header, "|---|---|" + ("---|" if goal else "") + "---|---|---|"]
    for summary, values in zip(summaries, runs):
        first = f" {summary['first_reward_episode'] or '-'} |" if goal else ""
        stopped = ["(stopped: diverged)"] if summary.get("stopped") else []
        per_episode = " ".join([f"{v:.3g}" for v in values] + stopped)
        rows.append(f"| {summary['variant']} | {summary['seed']} |{first} {per_episode or '-'} | "
                    f"{_cell(_last_mean(values, last))} | {summary['seconds']:.0f} |")
    return "\n".join(rows)


def variant_table(out: Path, summaries: list[dict], metric: str, last: int = 3) -> str:
    """Per variant: the mean over its runs of their `metric`'s mean over the last `last` episodes (as in `table`),
    and its range ('-' if a run of the variant stopped before its first episode ended, as its own mean in `table`)."""
    runs, last = _runs_metric(out, summaries, metric, last)
    tails: dict[str, list[float]] = {}
    for summary, values in zip(summaries, runs):
        tails.setdefault(summary["variant"], []).append(_last_mean(values, last))
    episodes = f"{last} episodes" if last != 1 else "episode"
    rows = [f"| variant | runs | {metric}, mean of the last {episodes} over the runs | lowest | highest |",
            "|---|---|---|---|---|"]
    rows += [f"| {variant} | {len(t)} | " + " | ".join(_cell(f(t)) for f in (np.mean, np.min, np.max)) + " |"
             for variant, t in tails.items()]  # nan-propagating: '-' if a run has no episode
    return "\n".join(rows)


def _runs_metric(out: Path, summaries: list[dict], metric: str, last: int) -> tuple[list[list[float]], int]:
    """Each run's `metric` per episode, and the episodes the tables average: `last`, or the longest run's if fewer
    (2 episodes have no mean of the last 3)."""
    runs = [run_metric(sweep_run_dir(out, summary["variant"], summary["seed"]), metric) for summary in summaries]
    return runs, min(last, max(map(len, runs))) if any(runs) else last


def _last_mean(values: list[float], last: int) -> float:
    return sum(values[-last:]) / len(values[-last:]) if values else float("nan")


def _cell(value: float) -> str:
    """A table's number, or '-' for nan (no number: a run without a finished episode, or a nan metric)."""
    return "-" if np.isnan(value) else f"{value:.3g}"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m dove_ref.plots", description="Figures of a DOVE run or sweep.")
    parser.add_argument("directory", type=Path)
    parser.add_argument("--sweep", action="store_true", help="the directory is a sweep: draw learning curves")
    parser.add_argument("--metric", nargs="+", action=Once, default=["return"],
                        help="sweep metrics, one figure each: keys of the runs' records (return, goal_steps, "
                             "mean_x_velocity, ...; default return)")
    args = parser.parse_args(argv)
    if not args.directory.is_dir():
        parser.error(f"{args.directory}: no such directory")
    try:
        paths = [plot_sweep(args.directory, m) for m in args.metric] if args.sweep else plot_run(args.directory)
    except (ValueError, ImportError) as err:
        parser.error(str(err))
    for path in paths:
        print(path)


if __name__ == "__main__":
    main()

"""Any gymnasium env with Box spaces: `tasks.get_task` and `Task.check_env`, examples/any_env.py, and a sweep or
a baseline of an env id."""

import json
import subprocess
import sys

import gymnasium
import numpy as np
import pytest
from gymnasium import spaces

from dove_ref import Config
from dove_ref.sweep import default_metrics, plan
from dove_ref.sweep import main as sweep_main
from dove_ref.tasks import TASKS, Task, get_task
from tests.builders import ROOT, load_example
from tests.run_helpers import SET, tiny_flags


class ActionEnv(gymnasium.Env):
    """A one-step env with a 1-d Box observation and the given action space."""

    observation_space = spaces.Box(-1.0, 1.0, (2,))

    def __init__(self, action_space: spaces.Space):
        self.action_space = action_space

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(2, dtype=np.float32), {}

    def step(self, action):
        return np.zeros(2, dtype=np.float32), 0.0, False, False, {}


@pytest.fixture
def registered():
    """Register ids for one test, each `ActionEnv` with its action space and time limit; removed afterwards."""
    ids = []

    def register(env_id: str, action_space: spaces.Space, max_episode_steps: int | None) -> Task:
        gymnasium.register(env_id, entry_point=lambda: ActionEnv(action_space), max_episode_steps=max_episode_steps,
                           disable_env_checker=True)
        ids.append(env_id)
        return get_task(env_id)

    yield register
    for env_id in ids:
        gymnasium.registry.pop(env_id)


def test_a_task_name_gives_the_task_and_an_env_id_a_task_with_the_config_defaults():
    assert get_task("sparse_mountain_car") is TASKS["sparse_mountain_car"]
    task = get_task("Pendulum-v1")
    assert (task.name, task.env_id, task.config, task.goal, task.plane) == ("Pendulum-v1", "Pendulum-v1", Config(),
                                                                            False, None)
    assert task.make_env().spec.id == "Pendulum-v1"
    assert get_task("dove_envs/SparseMountainCar-v0").dir_name == "dove_envs-SparseMountainCar-v0"


def test_an_env_id_with_a_module_imports_the_module_that_registers_it(tmp_path, monkeypatch):
    (tmp_path / "dove_test_registers.py").write_text(
        "import gymnasium\n"
        "gymnasium.register('DoveTestPendulum-v0', entry_point='gymnasium.envs.classic_control.pendulum:PendulumEnv',"
        " max_episode_steps=7)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "dove_test_registers", raising=False)
    try:
        task = get_task("dove_test_registers:DoveTestPendulum-v0")
        assert (task.name, task.env_id) == ("dove_test_registers:DoveTestPendulum-v0", "DoveTestPendulum-v0")
        assert task.dir_name == "dove_test_registers-DoveTestPendulum-v0"
        assert task.make_env().spec.max_episode_steps == 7
    finally:
        gymnasium.registry.pop("DoveTestPendulum-v0", None)
        sys.modules.pop("dove_test_registers", None)


@pytest.mark.parametrize("name, message", [
    ("Nope-v0", r"'Nope-v0' is neither a task \(sparse_pendulum, .*\) nor a registered gymnasium env id \(NameNot"),
    ("Pendulum", r"'Pendulum' is neither a task .* nor a registered gymnasium env id \(.*Pendulum"),
    ("no_such_module_anywhere:Pendulum-v1", r"\(ModuleNotFoundError: No module named 'no_such_module_anywhere'\)"),
])
def test_a_name_that_is_neither_a_task_nor_an_env_id_is_refused(name, message):
    with pytest.raises(ValueError, match=message):
        get_task(name)


def test_check_env_refuses_what_dove_cannot_drive_and_passes_what_it_can(registered):
    with pytest.raises(ValueError, match=r"CartPole-v1: action_space: DOVE needs a gymnasium\.spaces\.Box, got Disc"):
        get_task("CartPole-v1").check_env(Config())
    with pytest.raises(ValueError, match=r"FrozenLake-v1: observation_space: DOVE needs a gymnasium\.spaces\.Box"):
        get_task("FrozenLake-v1").check_env(Config())
    unbounded = registered("DoveTestUnbounded-v0", spaces.Box(-np.inf, np.inf, (1,)), 5)
    with pytest.raises(ValueError, match=r"DoveTestUnbounded-v0: action_space: expected finite bounds"):
        unbounded.check_env(Config())
    endless = registered("DoveTestEndless-v0", spaces.Box(-1.0, 1.0, (1,)), None)
    with pytest.raises(ValueError, match=r"DoveTestEndless-v0 has no time limit .* expected Config.N"):
        endless.check_env(Config())
    endless.check_env(Config(N=5))  # N bounds its episodes
    for name in ("Pendulum-v1", "MountainCarContinuous-v0", "sparse_pendulum", "hopper"):
        get_task(name).check_env(get_task(name).config)


def test_the_any_env_script_runs_an_env_id_into_its_default_directory(tmp_path):
    script = str(ROOT / "examples" / "any_env.py")
    done = subprocess.run([sys.executable, script, "Pendulum-v1", "--episodes", "1", *tiny_flags()],
                          capture_output=True, text=True, check=True, cwd=tmp_path)
    summary = json.loads((tmp_path / "runs" / "Pendulum-v1-dove-seed0" / "summary.json").read_text())
    assert (summary["task"], summary["env_id"], summary["episodes"]) == ("Pendulum-v1", "Pendulum-v1", 1)
    assert done.stdout.splitlines()[1].startswith("episode=1 return=")
    assert done.stdout.splitlines()[-1].startswith(f"# final_return={summary['returns'][0]} ")
    assert not (tmp_path / "runs" / "Pendulum-v1-dove-seed0" / "maps").exists()  # no plane for the maps


@pytest.mark.parametrize("argv, code, message", [
    (["CartPole-v1"], 2, "error: CartPole-v1: action_space: DOVE needs a gymnasium.spaces.Box, got Discrete"),
    (["Nope-v0"], 2, "any_env.py: error: 'Nope-v0' is neither a task"),
    ([], 2, "usage: python examples/any_env.py ENV_ID [flags]\nany_env.py: error: an env id is needed"),
    (["Pendulum-v1", "--T", "x"], 2, "usage: any_env.py Pendulum-v1 [--variant V]"),  # a usage line to paste
])
def test_the_any_env_script_refuses_an_env_it_cannot_run_before_writing_anything(argv, code, message, tmp_path):
    done = subprocess.run([sys.executable, str(ROOT / "examples" / "any_env.py"), *argv], capture_output=True,
                          text=True, cwd=tmp_path)
    assert done.returncode == code and message in done.stdout + done.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_sweep_runs_an_env_id_and_refuses_one_it_cannot_run(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    summaries = sweep_main(["Pendulum-v1", "--variants", "dve", "--seeds", "0", "--episodes", "1", "--workers", "1",
                            *SET])
    assert [(s["task"], s["variant"], s["episodes"]) for s in summaries] == [("Pendulum-v1", "dve", 1)]
    assert (tmp_path / "runs" / "sweep-Pendulum-v1" / "dve-seed0" / "summary.json").exists()
    printed = capsys.readouterr().out  # no goal region: a table of returns, none of goal steps
    assert "| variant | seed | return per episode |" in printed and "goal_steps" not in printed
    with pytest.raises(SystemExit):
        sweep_main(["CartPole-v1", "--out", str(tmp_path / "cartpole")])
    assert "CartPole-v1: action_space: DOVE needs a gymnasium.spaces.Box" in capsys.readouterr().err
    assert not (tmp_path / "cartpole").exists()
    with pytest.raises(ValueError, match="'Nope-v0' is neither a task"):
        plan("Nope-v0", ["dove"], [0], tmp_path / "nope")


def test_a_baseline_runs_on_an_env_id():
    """Pendulum-v1 starts at a random angle (seeded by the reset), so even holding still costs: each return < 0."""
    returns = load_example("random_baseline").baseline_returns("Pendulum-v1", 2, 0, "still")
    assert len(returns) == 2 and all(r < 0 for r in returns) and returns[0] != returns[1]


def test_a_baseline_of_an_env_without_a_time_limit_needs_n_and_stops_at_it(registered, capsys):
    baseline = load_example("random_baseline")
    one_step = baseline.baseline_returns("Pendulum-v1", 1, 0, "still", N=1)[0]  # first: without N's stop, the
    assert 0 > one_step > baseline.baseline_returns("Pendulum-v1", 1, 0, "still")[0]  # endless env never returns
    registered("DoveTestEndless-v0", spaces.Box(-1.0, 1.0, (1,)), None)
    with pytest.raises(SystemExit):
        baseline.main(["DoveTestEndless-v0", "--episodes", "1"])
    assert "has no time limit" in capsys.readouterr().err
    baseline.main(["DoveTestEndless-v0", "--episodes", "2", "--N", "3"])
    assert "episodes=2 mean_return=0.000" in capsys.readouterr().out


def test_a_sweep_tabulates_goal_steps_only_for_a_task_with_a_goal_region():
    assert default_metrics(TASKS["sparse_mountain_car"]) == ["return", "goal_steps"]
    assert default_metrics(TASKS["hopper"]) == ["return", "mean_x_velocity", "mean_healthy"]
    assert default_metrics(get_task("Pendulum-v1")) == ["return"]

"""dove_ref.maps: the Figure 1 maps over a plane of states, checked against the agent's networks state by state,
and the tasks' planes they are drawn on, against the envs' observations and state ranges."""

import numpy as np
import pytest
from dove_envs import sparse_mountain_car, sparse_pendulum

from dove_ref.maps import plane_maps, state_maps
from dove_ref.mlp import forward
from dove_ref.tasks import TASKS
from tests.builders import ready_agent

PLANE = TASKS["sparse_pendulum"].plane


@pytest.fixture(scope="module")
def agent():
    return ready_agent()[0]


def test_the_grid_has_x_along_columns_and_y_along_rows():
    X, Y = PLANE.grid(5)
    xs, ys = np.linspace(*PLANE.x_range, 5), np.linspace(*PLANE.y_range, 5)
    assert np.array_equal(X, np.tile(xs, (5, 1))) and np.array_equal(Y, np.tile(ys[:, None], (1, 5)))


def test_each_cell_of_the_plane_maps_is_the_state_maps_at_its_grid_point(agent):
    maps = plane_maps(agent, PLANE, size=5)
    for i, j in ((0, 4), (1, 3), (4, 0), (2, 2)):
        cell = state_maps(agent, PLANE.to_obs(maps["X"][i, j : j + 1], maps["Y"][i, j : j + 1]))
        for key, value in cell.items():
            assert maps[key][i, j] == pytest.approx(value[0], rel=1e-12, abs=1e-12), key


def test_reward_std_is_the_population_std_and_value_the_value_network_at_each_state(agent):
    """reward_std over the M particles with ddof 0, as r.std() of the rollouts; value V(s), not the UCB target."""
    obs = PLANE.to_obs(np.array([0.3, -2.0, 3.0]), np.array([1.0, 0.0, -6.0]))
    maps = state_maps(agent, obs)
    x = np.concatenate([obs, agent.act(obs)], axis=1)
    r = forward(agent.model, np.broadcast_to(x, (agent.config.M, *x.shape)))[0][..., obs.shape[1]]
    mean = r.sum(axis=0) / agent.config.M
    np.testing.assert_allclose(maps["reward_mean"], mean, rtol=1e-12)
    np.testing.assert_allclose(maps["reward_std"], np.sqrt(((r - mean) ** 2).sum(axis=0) / agent.config.M),
                               rtol=1e-10)
    assert np.array_equal(maps["value"], forward(agent.value, obs)[0][:, 0])


def test_the_plane_maps_hold_the_action_bounds_for_the_policy_maps_scale(agent):
    maps = plane_maps(agent, PLANE, size=3)
    low, high = agent.action_space.low[0], agent.action_space.high[0]
    assert (maps["action_low"], maps["action_high"]) == (low, high) and low < high
    assert maps["action_low"].dtype == maps["action_high"].dtype == np.float64


def test_the_plane_maps_hold_the_goal_regions_bounds_along_x(agent):
    from dove_envs import sparse_mountain_car, sparse_pendulum

    maps = plane_maps(agent, PLANE, size=3)
    assert np.array_equal(maps["goal_x"], [-sparse_pendulum.GOAL_ANGLE, sparse_pendulum.GOAL_ANGLE])
    assert maps["goal_x"].dtype == np.float64
    car = TASKS["sparse_mountain_car"].plane
    assert car.goal_x == (sparse_mountain_car.GOAL_POSITION, car.x_range[1]) == (0.45, 0.6)
    assert car.x_range == (-1.2, 0.6) and car.y_range == (-0.07, 0.07)
    assert TASKS["hopper"].plane is None


def test_only_the_goal_edges_inside_the_plane_are_drawn(monkeypatch, tmp_path):
    """The car's goal region runs from x = 0.45 to the plane's right edge, 0.6: one line, at 0.45. Skipped
    without matplotlib."""
    pytest.importorskip("matplotlib")
    from matplotlib.figure import Figure

    from dove_ref.plots import _map_panels

    plane = TASKS["sparse_mountain_car"].plane
    X, Y = plane.grid(5)
    maps = {"X": X, "Y": Y, "x_label": np.array(plane.x_label), "y_label": np.array(plane.y_label),
            "goal_x": np.array(plane.goal_x), "value": X + Y}
    drawn = []
    monkeypatch.setattr(Figure, "savefig", lambda fig, *_, **__: drawn.append(fig))
    _map_panels(maps, ["value"], "car", tmp_path / "value.png")
    [ax] = [ax for ax in drawn[0].axes if ax.get_title()]
    assert [line.get_xdata()[0] for line in ax.lines] == [0.45]


def test_compared_maps_share_the_range_of_their_finite_values():
    from dove_ref.plots import _shared_limits

    before = {"value": np.array([[1.0, np.nan], [3.0, -np.inf]]), "sigma": np.full((2, 2), np.nan)}
    after = {"value": np.array([[0.5, 2.0], [np.inf, 2.5]]), "sigma": np.full((2, 2), np.nan)}
    assert _shared_limits([before, after], ["value", "sigma"]) == {"value": (0.5, 3.0)}  # sigma: none finite


def test_task_planes_map_their_points_to_the_envs_observations():
    """The Figure 1 maps evaluate the agent at plane.to_obs(x, y): it must be the env's observation of (x, y)."""
    th, thdot = np.array([0.0, 0.5, -3.0]), np.array([1.0, -2.0, 7.5])
    np.testing.assert_allclose(TASKS["sparse_pendulum"].plane.to_obs(th, thdot),
                               np.stack([np.cos(th), np.sin(th), thdot], axis=-1), rtol=0, atol=1e-15)
    x, v = np.array([0.5, -1.0]), np.array([0.01, -0.05])
    assert np.array_equal(TASKS["sparse_mountain_car"].plane.to_obs(x, v), [[0.5, 0.01], [-1.0, -0.05]])


def test_task_planes_span_the_envs_state_ranges():
    """A plane's ranges are the observation Box's bounds of its coordinates (theta, not observed, is (-pi, pi))."""
    car, car_box = TASKS["sparse_mountain_car"].plane, sparse_mountain_car.SparseMountainCarEnv().observation_space
    assert np.array_equal(np.float32([car.x_range, car.y_range]), np.stack([car_box.low, car_box.high], axis=-1))
    pend, pend_box = TASKS["sparse_pendulum"].plane, sparse_pendulum.SparsePendulumEnv().observation_space
    assert pend.x_range == (-np.pi, np.pi)
    assert pend.y_range == (pend_box.low[2], pend_box.high[2]) == (-8.0, 8.0)


def test_the_policy_map_is_the_first_action_dimension():
    """plane_maps scales the policy map by the first action's bounds: with a 2-d action, the map must be a[:, 0]
    (with one action, as in every task, any column would pass)."""
    from gymnasium import spaces

    from dove_ref import DOVE
    from tests.builders import TINY_AGENT

    obs_space = spaces.Box(-1.0, 1.0, (3,), dtype=np.float64)
    agent = DOVE(obs_space, spaces.Box(np.array([-1.0, -2.0]), np.array([1.0, 2.0]), dtype=np.float64), TINY_AGENT)
    obs = np.random.default_rng(0).uniform(-1.0, 1.0, (6, 3))
    actions = agent.act(obs)
    assert not np.array_equal(actions[:, 0], actions[:, 1])
    np.testing.assert_array_equal(state_maps(agent, obs)["action"], actions[:, 0])


def test_the_plane_maps_hold_the_planes_axis_labels(agent):
    maps = plane_maps(agent, PLANE, size=3)
    assert (str(maps["x_label"]), str(maps["y_label"])) == (PLANE.x_label, PLANE.y_label)
    assert PLANE.x_label != PLANE.y_label

"""`DOVE`'s initial policy: it produces no visible motion on any action box, reads states in units of the
observation scale, and acts deterministically."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces

from dove_ref import DOVE, Config
from tests.agent_envs import HOPPER_ACT, HOPPER_OBS, OFF_CENTRE_ACT, pendulum, trained


@pytest.mark.parametrize(
    ("obs_space", "act_space"),
    [
        (pendulum().observation_space, pendulum().action_space),
        (HOPPER_OBS, HOPPER_ACT),
        (spaces.Box(-5.0, 5.0, (4,), np.float32), OFF_CENTRE_ACT),
    ],
)
def test_initial_policy_produces_no_visible_motion(obs_space, act_space):
    cfg = Config()
    agent = DOVE(obs_space, act_space, cfg)
    rng = np.random.default_rng(0)
    n = obs_space.shape[0]
    low = np.where(np.isfinite(obs_space.low), obs_space.low, -100.0)
    high = np.where(np.isfinite(obs_space.high), obs_space.high, 100.0)
    obs = rng.uniform(low, high, (2000, n))
    obs[:500] = rng.standard_normal((500, n))  # near the origin as well as over the whole box
    centre = (act_space.high.astype(np.float64) + act_space.low.astype(np.float64)) / 2.0
    half = (act_space.high.astype(np.float64) - act_space.low.astype(np.float64)) / 2.0
    # the pre-tanh output z = h @ (policy_init_scale W) with |h| <= 1 (tanh) and |W| <= 1/sqrt(d), d the last hidden
    # width: |a - centre| <= half |tanh z| <= half policy_init_scale sqrt(d), a bound that scales with the init
    bound = half * cfg.policy_init_scale * np.sqrt(cfg.policy_hidden[-1])
    actions = agent.act(obs)
    assert actions.shape == (2000, act_space.shape[0]) and actions.dtype == np.float64
    assert np.all(np.abs(actions - centre) <= bound) and np.abs(actions - centre).max() <= 1e-3  # Config's claim
    assert np.abs(actions - centre).max() > bound.min() / 100  # the bound is not vacuous: the policy does act
    for x in obs[:50]:  # one observation at a time, too
        a = agent.act(x)
        assert a.shape == act_space.shape and np.all(np.abs(a - centre) <= bound)


def test_the_networks_read_states_in_units_of_the_observation_scale_and_the_policy_spans_its_box():
    """Policy and V see s / obs_scale (the car's velocity is 0.07 wide, its position 1.8), and a saturated
    policy reaches either bound of an off-centre action box."""
    obs_space = spaces.Box(np.array([-1.2, -0.07]), np.array([0.6, 0.07]), dtype=np.float64)
    agent = DOVE(obs_space, OFF_CENTRE_ACT, Config())
    np.testing.assert_allclose(agent.obs_scale, [0.9, 0.07], rtol=1e-15)  # the Box's half-ranges
    for net in (agent.policy, agent.value):
        np.testing.assert_array_equal(net["in_std"], agent.obs_scale)
    last = f"b{len(Config().policy_hidden)}"
    for sign, bound in ((1.0, OFF_CENTRE_ACT.high), (-1.0, OFF_CENTRE_ACT.low)):
        agent.policy = {**agent.policy, last: np.full(2, sign * 40.0)}  # tanh(+-40) = +-1 in float64
        np.testing.assert_array_equal(agent.act(np.zeros(2)), bound)


def test_act_is_deterministic():
    env = pendulum()
    agent, _ = trained(0)
    obs = np.random.default_rng(1).uniform(env.observation_space.low, env.observation_space.high, (20, 3))
    for x in obs:
        assert np.array_equal(agent.act(x), agent.act(x))
    assert np.array_equal(agent.act(obs), agent.act(obs))
    other = DOVE(env.observation_space, env.action_space, Config(seed=5))
    assert np.array_equal(other.act(obs[0]), DOVE(env.observation_space, env.action_space, Config(seed=5)).act(obs[0]))

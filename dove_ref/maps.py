"""What the agent believes over a 2-d plane of states: the panels of the paper's Figure 1.

For each state s of a grid over a plane (for the pendulum: angle x angular velocity):

    reward_mean, reward_std   mean and std over the M particles of r_i(s, pi(s))      Fig. 1 (A)
    value                     the optimistic value V(s), eq. (6)                      Fig. 1 (B, D, E)
    return_std                sigma of eq. (4) for a rollout from s                   Fig. 1 (B, D, E), ours*
    ucb                       mu + beta * sigma of eq. (5) from s
    action                    pi(s), first action dimension                           Fig. 1 (C)

*V is one network and has no std of its own: the figure's "value ... standard deviation" is shown as the
particles' spread sigma of the T-step return from s under pi, V(s_T) included (our reading).
Computed with the same functions the agent trains with; no plotting here (see plots.py).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dove_ref.agent import DOVE
from dove_ref.ensemble import model_step
from dove_ref.mlp import forward
from dove_ref.rollout import ucb_returns


@dataclass(frozen=True)
class Plane:
    """A 2-d plane of states: axis labels and ranges, and the map from plane points to observations."""

    x_label: str
    x_range: tuple[float, float]
    y_label: str
    y_range: tuple[float, float]
    to_obs: Callable[[np.ndarray, np.ndarray], np.ndarray]
    """(x (G,), y (G,)) -> observations (G, n)."""
    goal_x: tuple[float, float] | None = None
    """The goal region's bounds along x (the maps draw those inside x_range as dashed lines), or None."""

    def grid(self, size: int) -> tuple[np.ndarray, np.ndarray]:
        """Meshgrid arrays X, Y of shape (size, size), y along rows."""
        xs = np.linspace(*self.x_range, size)
        ys = np.linspace(*self.y_range, size)
        return np.meshgrid(xs, ys)


def state_maps(agent: DOVE, obs: np.ndarray) -> dict[str, np.ndarray]:
    """The maps of the module docstring at observations obs (G, n); each value has shape (G,)."""
    cfg = agent.config
    a = agent.act(obs)
    M = cfg.M
    _, r, _ = model_step(agent.model, np.broadcast_to(obs, (M, *obs.shape)), np.broadcast_to(a, (M, *a.shape)))
    out = ucb_returns(agent.policy, agent.model, agent.value, obs, **agent.rollout_kwargs)
    return {
        "reward_mean": r.mean(axis=0),
        "reward_std": r.std(axis=0),
        "value": forward(agent.value, obs)[0][:, 0],
        "return_std": out.sigma,
        "ucb": out.ucb,
        "action": a[:, 0],
    }


def plane_maps(agent: DOVE, plane: Plane, size: int = 41) -> dict[str, np.ndarray]:
    """`state_maps` on a size x size grid over `plane`: each map (size, size), plus the grid X, Y, the labels,
    the bounds of the action's first dimension (action_low, action_high: the policy map's scale) and the
    plane's goal_x (2,) if it has one."""
    X, Y = plane.grid(size)
    maps = state_maps(agent, plane.to_obs(X.ravel(), Y.ravel()))
    labels = {"x_label": np.array(plane.x_label), "y_label": np.array(plane.y_label)}
    low, high = agent.action_space.low[0], agent.action_space.high[0]
    bounds = {"action_low": np.float64(low), "action_high": np.float64(high)}
    goal = {} if plane.goal_x is None else {"goal_x": np.array(plane.goal_x, dtype=np.float64)}
    return {"X": X, "Y": Y, **labels, **bounds, **goal, **{k: v.reshape(X.shape) for k, v in maps.items()}}

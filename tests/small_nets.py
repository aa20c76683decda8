"""A small Config, its networks and a batch of initial states, shared by the bad-input test files
(test_bad_input_*.py)."""

from __future__ import annotations

import numpy as np

from dove_ref.config import Config
from dove_ref.networks import init_model, init_policy, init_value

SMALL = Config(M=2, T=2, B=2, N=5, batch_size=4, model_hidden=(8,), policy_hidden=(8,), value_hidden=(8,),
               model_steps=2, model_batch_size=4)


def networks(cfg: Config = SMALL, n: int = 3, m: int = 1):
    rng = np.random.default_rng(0)
    scale = np.ones(n)
    return (init_policy(rng, scale, np.zeros(m), np.ones(m), cfg), init_model(rng, n, m, cfg),
            init_value(rng, scale, cfg))


S0 = np.random.default_rng(1).normal(size=(4, 3))

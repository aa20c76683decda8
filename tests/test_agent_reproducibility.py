"""`DOVE` is reproducible: the same seed gives bit-identical networks, memory and records, another seed other
numbers, and an episode of training changes every network."""

from __future__ import annotations

import numpy as np

from dove_ref import DOVE
from dove_ref.checkpoint import agent_state
from tests.agent_envs import pendulum, trained
from tests.builders import TINY_AGENT as TINY


def test_same_seed_gives_bit_identical_parameters_and_memory():
    (a, rec_a), (b, rec_b) = trained(3), trained(3)
    assert a.episode == b.episode == 2 and len(a.memory) == 2 * TINY.N
    arrays_a, arrays_b = agent_state(a), agent_state(b)
    assert arrays_a.keys() == arrays_b.keys()
    for key in arrays_a:
        assert np.array_equal(arrays_a[key], arrays_b[key]), key
    for ra, rb in zip(rec_a, rec_b):
        assert {k: v for k, v in ra.items() if k != "seconds"} == {k: v for k, v in rb.items() if k != "seconds"}


def test_different_seed_gives_different_parameters():
    (a, _), (b, _) = trained(3), trained(4)
    arrays_a, arrays_b = agent_state(a), agent_state(b)
    for key in ("policy/W0", "value/W0", "model/W0", "model/W1", "memory/s", "memory/a"):
        assert not np.array_equal(arrays_a[key], arrays_b[key]), key


def test_training_changes_every_network():
    env = pendulum()
    agent = DOVE(env.observation_space, env.action_space, TINY)
    before = {k: v.copy() for k, v in agent_state(agent).items()}
    agent.train(env, episodes=1)
    for key in ("policy/W0", "policy/W1", "value/W0", "model/W0", "model/W2"):
        assert not np.array_equal(before[key], agent_state(agent)[key]), key

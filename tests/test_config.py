"""`Config`: valid defaults, frozen, dict round trip, a docstring per field, clear errors on bad values."""

from __future__ import annotations

import ast
import dataclasses
import inspect
import json
import math

import pytest

from dove_ref import config as config_module
from dove_ref.config import Config


def test_defaults_are_valid_and_the_paper_ensemble_size():
    cfg = Config()
    assert cfg.M == 5  # the paper's M (section 7)
    assert 0.0 <= cfg.gamma < 1.0 and cfg.beta >= 0.0 and cfg.eps_sigma > 0.0
    assert Config(**dataclasses.asdict(cfg)) == cfg


def test_frozen():
    cfg = Config()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.beta = 0.0  # type: ignore[misc]
    assert cfg.beta == Config().beta


def test_to_dict_from_dict_round_trip_through_json():
    cfg = Config(K=3, N=50, M=2, beta=0.0, model_hidden=(8, 4), policy_hidden=(), seed=7)
    data = cfg.to_dict()
    assert set(data) == {f.name for f in dataclasses.fields(Config)}
    back = Config.from_dict(json.loads(json.dumps(data)))
    assert back == cfg
    assert back.model_hidden == (8, 4) and isinstance(back.model_hidden, tuple)
    assert Config.from_dict(Config().to_dict()) == Config()


def test_from_dict_rejects_unknown_keys():
    data = {**Config().to_dict(), "bta": 2.0, "horizon": 3}
    with pytest.raises(ValueError, match=r"unknown fields \['bta', 'horizon'\]"):
        Config.from_dict(data)


def test_from_dict_validates_values():
    with pytest.raises(ValueError, match=r"Config\.T"):
        Config.from_dict({"T": 0})


def test_every_field_has_a_docstring_in_the_source():
    """Each annotated field of the class body is followed by a string literal (its docstring)."""
    tree = ast.parse(inspect.getsource(config_module))
    (cls,) = [node for node in tree.body if isinstance(node, ast.ClassDef) and node.name == "Config"]
    fields = []
    for stmt, following in zip(cls.body, [*cls.body[1:], None]):
        if isinstance(stmt, ast.AnnAssign):
            name = stmt.target.id  # type: ignore[attr-defined]
            fields.append(name)
            documented = (
                isinstance(following, ast.Expr)
                and isinstance(following.value, ast.Constant)
                and isinstance(following.value.value, str)
                and following.value.value.strip() != ""
            )
            assert documented, f"Config.{name} has no docstring"
    assert fields == [f.name for f in dataclasses.fields(Config)]


BAD_VALUES = [
        ({"beta": -1}, r"Config.beta: expected a finite beta >= 0 \(beta = 0 is greedy\), got -1"),
        ({"beta": math.nan}, r"Config.beta: expected a finite beta >= 0"),
        ({"M": 0}, r"Config.M: expected an integer >= 1, got 0"),
        ({"M": 2.0}, r"Config.M: expected an integer >= 1"),
        ({"M": True}, r"Config.M: expected an integer >= 1"),
        ({"T": 0}, r"Config.T: expected an integer >= 1, got 0"),
        ({"K": -1}, r"Config.K"),
        ({"B": 0}, r"Config.B"),
        ({"value_steps": 0}, r"Config.value_steps: expected an integer >= 1, got 0"),
        ({"batch_size": 0}, r"Config.batch_size"),
        ({"N": 0}, r"Config.N: expected None or an integer >= 1"),
        ({"gamma": 1.0}, r"Config.gamma: expected a value in \[0, 1\), got 1.0"),
        ({"gamma": -0.1}, r"Config.gamma: expected a value in \[0, 1\), got -0.1"),
        ({"gamma": math.nan}, r"Config.gamma"),
        ({"eps_sigma": 0.0}, r"Config.eps_sigma: expected a finite value > 0"),
        ({"model_lr": math.inf}, r"Config.model_lr: expected a finite value > 0"),
        ({"perturb_scale": -1.0}, r"Config.perturb_scale"),
        ({"adam_beta1": 1.0}, r"Config.adam_beta1"),
        ({"model_activation": "gelu"}, r"Config.model_activation: expected one of \[.*'tanh'.*\], got 'gelu'"),
        ({"policy_activation": "Tanh"}, r"Config.policy_activation"),
        ({"value_activation": ""}, r"Config.value_activation"),
        ({"model_hidden": [64, 64]}, r"Config.model_hidden: expected a tuple of integers >= 1, got \[64, 64\]"),
        ({"policy_hidden": (64, 0)}, r"Config.policy_hidden: expected a tuple of integers >= 1"),
        ({"value_hidden": (64, -3)}, r"Config.value_hidden"),
        ({"value_hidden": (1.5,)}, r"Config.value_hidden"),
        ({"model_hidden": 64}, r"Config.model_hidden"),
        ({"model_hidden": (True, 8)}, r"Config.model_hidden"),  # bool is rejected for M, K, ... too
        ({"seed": -1}, r"Config.seed"),
        ({"clip_rollout_states": 1}, r"Config.clip_rollout_states: expected True or False, got 1"),
        ({"clip_rollout_states": "false"}, r"Config.clip_rollout_states"),
        ({"divergence_factor": 0.0}, r"Config.divergence_factor: expected a value > 0 \(inf: off\), got 0.0"),
        ({"divergence_factor": float("nan")}, r"Config.divergence_factor"),
        ({"perturb_cap": 0.0}, r"Config.perturb_cap: expected a value > 0 \(inf: off\), got 0.0"),
        ({"perturb_cap": float("nan")}, r"Config.perturb_cap"),
        ({"unperturbed_fraction": 1.5}, r"Config.unperturbed_fraction: expected a value in \[0, 1\], got 1.5"),
        ({"unperturbed_fraction": -0.1}, r"Config.unperturbed_fraction"),
        ({"unperturbed_fraction": float("nan")}, r"Config.unperturbed_fraction"),
        ({"model_steps": 0}, r"Config.model_steps: expected an integer >= 1, got 0"),
        ({"model_batch_size": 0}, r"Config.model_batch_size: expected an integer >= 1, got 0"),
        ({"perturb_floor": 0.0}, r"Config.perturb_floor: expected a finite value > 0, got 0.0"),
        ({"input_std_floor": -0.1}, r"Config.input_std_floor: expected a finite value > 0"),
        ({"target_std_floor": 0.0}, r"Config.target_std_floor: expected a finite value > 0"),
        ({"reward_std_floor": math.inf}, r"Config.reward_std_floor: expected a finite value > 0"),
        ({"policy_lr": 0.0}, r"Config.policy_lr: expected a finite value > 0"),
        ({"policy_init_scale": 0.0}, r"Config.policy_init_scale: expected a finite value > 0"),
        ({"value_lr": math.nan}, r"Config.value_lr: expected a finite value > 0"),
        ({"value_init_scale": 0.0}, r"Config.value_init_scale: expected a finite value > 0"),
        ({"value_std_floor": 0.0}, r"Config.value_std_floor: expected a finite value > 0, got 0.0"),
        ({"adam_eps": 0.0}, r"Config.adam_eps: expected a finite value > 0"),
        ({"squash_penalty": -1.0}, r"Config.squash_penalty: expected a finite value >= 0, got -1.0"),
        ({"value_target_tau": 0.0}, r"Config.value_target_tau: expected a value in \(0, 1\], got 0.0"),
        ({"adam_beta2": 1.0}, r"Config.adam_beta2: expected a value in \[0, 1\), got 1.0"),
]
"""A refused value of each Config field (some more than one), and the start of its message."""


@pytest.mark.parametrize(("overrides", "match"), BAD_VALUES)
def test_bad_values_raise_a_clear_value_error(overrides, match):
    with pytest.raises(ValueError, match=match):
        Config(**overrides)


def test_every_config_field_has_a_refused_value_among_the_bad_values():
    covered = {name for overrides, _ in BAD_VALUES for name in overrides}
    assert [f.name for f in dataclasses.fields(Config) if f.name not in covered] == []


def test_adam_kwargs_and_rollout_kwargs_carry_the_configs_values():
    cfg = Config(adam_beta1=0.5, adam_beta2=0.9, adam_eps=1e-6, T=7, gamma=0.9, beta=0.3, eps_sigma=1e-4)
    assert cfg.adam_kwargs == {"beta1": 0.5, "beta2": 0.9, "eps": 1e-6}
    assert cfg.rollout_kwargs == {"T": 7, "gamma": 0.9, "beta": 0.3, "eps_sigma": 1e-4}


def test_boundary_values_are_accepted():
    for given in ({"beta": 0.0, "gamma": 0.0, "M": 1, "T": 1, "perturb_scale": 0.0, "policy_hidden": (), "N": 1},
                  {"divergence_factor": float("inf")},  # the check off
                  {"perturb_cap": float("inf"), "unperturbed_fraction": 0.0},  # the defaults: Algorithm 1's draws
                  {"perturb_cap": 1e-9, "unperturbed_fraction": 1.0}):
        cfg = Config(**given)
        assert {k: getattr(cfg, k) for k in given} == given  # kept as given, not changed on the way in


# Adam's betas are in [0, 1), as in torch; examples/probes.md ran the car with adam_beta1=0.0
def test_adam_betas_of_zero_are_accepted():
    cfg = Config(adam_beta1=0.0, adam_beta2=0.0)
    assert cfg.adam_kwargs == {"beta1": 0.0, "beta2": 0.0, "eps": 1e-8}

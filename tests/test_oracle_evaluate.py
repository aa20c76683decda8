"""`oracle.evaluate`: its output keys, shapes and dtypes, the README's formulas, and every gradient key
(dJ, dP, dL_value, dL_model) against finite differences on random cases."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dove_ref import oracle
from dove_ref.mlp import ACTIVATIONS, forward, n_layers, trainable_keys
from dove_ref.rollout import ucb_rollout
from tests.gradcheck import FD, FD_RESOLUTION, assert_grad_close, numerical_param_vjp
from tests.oracle_helpers import small_case


# --- evaluate -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("sizes", [{"M": 1, "T": 1, "B": 1}, {"M": 4, "T": 3, "B": 2, "hidden": (3, 4)}])
def test_evaluate_keys_shapes_dtypes(sizes):
    case = small_case(2, **sizes)
    out = oracle.evaluate(case)
    assert list(out) == oracle.output_keys(case)
    M, B, n = sizes["M"], sizes["B"], 3
    assert out["eta"].shape == (M, B)  # ensemble axis first
    assert out["mu"].shape == out["sigma"].shape == out["ucb"].shape == (B,)
    assert out["J"].shape == out["L_value"].shape == out["L_model"].shape == ()
    assert out["dJ/s0"].shape == (B, n)
    for net, prefix in (("policy", "dJ/policy/"), ("value", "dL_value/value/"), ("model", "dL_model/model/")):
        for key in trainable_keys(oracle.net_params(case, net)):
            assert out[prefix + key].shape == case[f"{net}/{key}"].shape
    for key in oracle.adam_keys(case):
        for part in ("new_param", "new_m", "new_v"):
            assert out[f"adam/{part}/{key}"].shape == case[f"adam/param/{key}"].shape
    assert all(v.dtype == np.float64 and np.all(np.isfinite(v)) for v in out.values())


def test_evaluate_follows_the_documented_formulas():
    """Eqs. (4)-(6) and Adam, written out here from the README, on evaluate's own eta."""
    case = small_case(5, M=4, B=3)
    out = oracle.evaluate(case)
    eta, beta, eps_sigma = out["eta"], float(case["beta"]), float(case["eps_sigma"])
    np.testing.assert_allclose(out["mu"], eta.mean(axis=0), rtol=1e-15)
    np.testing.assert_allclose(out["sigma"], np.sqrt(((eta - eta.mean(0)) ** 2).mean(0) + eps_sigma), rtol=1e-14)
    np.testing.assert_allclose(out["ucb"], out["mu"] + beta * out["sigma"], rtol=1e-15)
    np.testing.assert_allclose(out["J"], out["ucb"].mean(), rtol=1e-15)
    V = forward(oracle.net_params(case, "value"), case["s0"])[0][:, 0]
    np.testing.assert_allclose(out["L_value"], np.mean((V - out["ucb"]) ** 2), rtol=1e-14)
    t = int(case["adam/step"]) + 1
    lr, b1, b2, eps = (float(case[f"adam/{k}"]) for k in ("lr", "beta1", "beta2", "eps"))
    for key in oracle.adam_keys(case):
        g, m, v = (case[f"adam/{p}/{key}"] for p in ("grad", "m", "v"))
        m1, v1 = b1 * m + (1 - b1) * g, b2 * v + (1 - b2) * g * g
        p1 = case[f"adam/param/{key}"] - lr * (m1 / (1 - b1**t)) / (np.sqrt(v1 / (1 - b2**t)) + eps)
        np.testing.assert_allclose(out[f"adam/new_m/{key}"], m1, rtol=1e-14)
        np.testing.assert_allclose(out[f"adam/new_v/{key}"], v1, rtol=1e-14)
        np.testing.assert_allclose(out[f"adam/new_param/{key}"], p1, rtol=1e-14)


def test_evaluate_single_member_has_sigma_sqrt_eps():
    case = small_case(4, M=1)
    out = oracle.evaluate(case)
    np.testing.assert_array_equal(out["sigma"], np.full(4, np.sqrt(float(case["eps_sigma"]))))


def test_evaluate_does_not_modify_the_case():
    case = small_case(6)
    before = {k: v.copy() for k, v in case.items()}
    oracle.evaluate(case)
    assert all(np.array_equal(case[k], before[k]) for k in before)


# --- finite differences for every gradient key ------------------------------------------------------------
@st.composite
def cases(draw):
    acts = st.sampled_from(["tanh", "swish", "softplus"])
    return oracle.random_case(
        draw(st.integers(0, 2**31 - 1)),
        n=draw(st.integers(1, 3)), m=draw(st.integers(1, 2)), M=draw(st.integers(1, 3)),
        B=draw(st.integers(1, 3)), T=draw(st.integers(1, 3)), batch=draw(st.integers(1, 3)),
        hidden=tuple(draw(st.lists(st.integers(1, 4), min_size=1, max_size=2))),
        activation=draw(acts), model_activation=draw(acts), value_activation=draw(acts),
    )


def J_of(case: oracle.Case) -> float:
    """J = mean(ucb) of the case's rollout (forward only)."""
    kw = {"T": int(case["T"]), "gamma": float(case["gamma"]), "beta": float(case["beta"]),
          "eps_sigma": float(case["eps_sigma"])}
    nets = [oracle.net_params(case, net) for net in oracle.NETS]
    return ucb_rollout(*nets, case["s0"], **kw)[0].J


def L_model_of(case: oracle.Case) -> float:
    """Eq. (1) as the README writes it (forward only)."""
    model = oracle.net_params(case, "model")
    s, a, s_next, r = (case[f"batch/{k}"] for k in ("s", "a", "s_next", "r"))
    tau = np.concatenate([s_next - s, r[..., None]], axis=-1)
    e = (forward(model, np.concatenate([s, a], axis=-1))[0] - tau) / model["out_std"]
    return float(np.sum(e * e) / (s.shape[0] * s.shape[1]))


def assert_gradient(f, case: oracle.Case, case_key: str, analytic: np.ndarray) -> None:
    """Compared at a scale of at least FD_RESOLUTION * |f|: a key whose gradient is far below |f| (a policy with
    little influence in a tiny random case: 1e-5 next to |J| ~ 4) is not held to RTOL relative to its own,
    noise-sized, scale. Any gradient above 1e-5 |f| is held to RTOL relative to its own scale."""
    numeric = numerical_param_vjp(f, case, case_key, np.array(1.0), **FD)
    floor = FD_RESOLUTION * abs(f(case))
    assert_grad_close(analytic, numeric, f"{case_key} (evaluate vs finite differences)", scale_floor=floor)


@given(case=cases())
def test_dJ_matches_finite_differences(case):
    out = oracle.evaluate(case)
    for key in trainable_keys(oracle.net_params(case, "policy")):
        assert_gradient(J_of, case, f"policy/{key}", out[f"dJ/policy/{key}"])
    assert_gradient(J_of, case, "s0", out["dJ/s0"])


@given(case=cases())
def test_P_and_dP_match_the_readme_formula_and_finite_differences(case):
    out = oracle.evaluate(case)

    def P_of(c: oracle.Case) -> float:  # the README's formula: z_k from the network equations
        policy = oracle.net_params(c, "policy")
        k = n_layers(policy) - 1
        h = (c["s0"] - policy["in_mean"]) / policy["in_std"]
        f = ACTIVATIONS[str(policy["hidden_activation"])].f
        for i in range(k):
            h = f(h @ policy[f"W{i}"] + policy[f"b{i}"])
        z = h @ policy[f"W{k}"] + policy[f"b{k}"]
        return float(c["squash_penalty"] * np.mean(z**2))

    assert P_of(case) == pytest.approx(float(out["P"]), rel=1e-12)
    for key in trainable_keys(oracle.net_params(case, "policy")):
        assert_gradient(P_of, case, f"policy/{key}", out[f"dP/policy/{key}"])


@given(case=cases())
def test_dL_value_matches_finite_differences_with_the_target_fixed(case):
    out = oracle.evaluate(case)
    target = out["ucb"]  # held fixed: perturbing value weights must not move it

    def L_value(c: oracle.Case) -> float:
        V = forward(oracle.net_params(c, "value"), c["s0"])[0][:, 0]
        return float(np.mean((V - target) ** 2))

    assert L_value(case) == pytest.approx(float(out["L_value"]), rel=1e-14)
    for key in trainable_keys(oracle.net_params(case, "value")):
        assert_gradient(L_value, case, f"value/{key}", out[f"dL_value/value/{key}"])


@given(case=cases())
def test_dL_model_matches_finite_differences(case):
    out = oracle.evaluate(case)
    assert L_model_of(case) == pytest.approx(float(out["L_model"]), rel=1e-14)
    for key in trainable_keys(oracle.net_params(case, "model")):
        assert_gradient(L_model_of, case, f"model/{key}", out[f"dL_model/model/{key}"])

"""A fuzz review of the public functions: each case here was a misleading message, a TypeError, or a silent
complex, inf or NaN, and now raises a ValueError naming what was wrong."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from dove_ref import adam, ensemble, mlp, normalizer, oracle, value
from dove_ref.config import Config
from tests.small_nets import S0, networks


@pytest.mark.parametrize(
    ("grads", "state", "match"),
    [
        # W1 is a parameter with W0's shape but no moments: the message said the equal shapes did not match
        ({"W1": np.ones(3)}, {}, r"gradient 'W1' has no Adam moments: 'W1' is not among the state's keys \['W0'\]"),
        ({"W0": np.ones(3, dtype=object)}, {}, r"gradient 'W0': expected float64, got object"),  # was a TypeError
        ({"W0": np.ones(3, dtype=complex)}, {}, r"gradient 'W0': expected float64, got complex128"),  # was complex
        ({"W0": np.ones(3)}, {"step": -1}, r"state\.step \(steps already taken\): expected an integer >= 0, got -1"),
        ({"W0": np.ones(3)}, {"step": 1.5}, r"state\.step .*expected an integer >= 0, got 1\.5"),
        ({"W0": np.ones(3)}, {"v": {"W0": np.array([1.0, -1e-3, 1.0])}},
         r"state\.v\['W0'\]: expected second moments >= 0 .*got -0\.001"),  # was a NaN parameter
        ({"W0": np.ones(3)}, {"v": {"W0": np.array([1.0, np.nan, 1.0])}}, r"state\.v\['W0'\]: .* got nan"),
        ({"W0": np.ones(3)}, {"m": {"W0": np.ones((2, 3))}}, r"state\.m\['W0'\]: expected the parameter's shape"),
        ({"W0": np.ones(3)}, {"m": {"W0": np.array([0.0, np.nan, 0.0])}},  # was a NaN parameter
         r"state\.m\['W0'\]: expected finite values, found 1 NaN/inf \(first at index \(1,\): nan\)"),
    ],
    ids=["no moments", "object", "complex", "step -1", "step 1.5", "v < 0", "v nan", "m of another shape", "m nan"],
)
def test_adam_step_names_a_gradient_without_moments_and_refuses_what_would_give_no_real_step(grads, state, match):
    params = {"W0": np.ones(3), "W1": np.ones(3)}
    opt = adam.adam_init(params, ["W0"])._replace(**state)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # refused before any NumPy warning of a NaN
        with pytest.raises(ValueError, match=rf"^adam_step: {match}"):
            adam.adam_step(params, grads, opt, lr=1e-3)


@pytest.mark.parametrize("dtype", [complex, object, np.float32])
def test_mlp_backward_checks_the_dtype_of_dy_as_forward_checks_x(dtype):
    params = mlp.init_mlp(np.random.default_rng(0), (3, 4, 2), hidden_activation="tanh")
    _, cache = mlp.forward(params, S0)
    for fn in (mlp.backward, mlp.param_backward, mlp.input_backward):
        with pytest.raises(ValueError, match=rf"mlp backward dy: expected a float64 NumPy array, got ndarray "
                                             rf"{np.dtype(dtype)}"):
            fn(params, cache, np.ones((4, 2), dtype=dtype))


def test_empty_batches_are_refused_where_their_mean_would_be_nan():
    _, model, _ = networks()
    s, a, r = np.zeros((2, 0, 3)), np.zeros((2, 0, 1)), np.zeros((2, 0))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a mean over nothing warned, then returned nan
        with pytest.raises(ValueError, match=r"model_loss s: expected a batch \(M, b, n\) of b >= 1 transitions"):
            ensemble.model_loss(model, s, a, s, r)
        with pytest.raises(ValueError, match=r"explained_variance: .* of one shape \(B,\) with B >= 1, got \(0,\)"):
            value.explained_variance(np.ones(0), np.ones(0), 1.0)
        case = oracle.random_case(0)
        case.update({key: case[key][:, :0] for key in ("batch/s", "batch/a", "batch/s_next", "batch/r")})
        with pytest.raises(ValueError, match=r"batch/s: expected shape \(M, b, n\) with b >= 1, got \(3, 0, 3\)"):
            oracle.evaluate(case)


@pytest.mark.parametrize(("data", "match"), [
    ([[1e200, 0.0], [-1e200, 0.0]], r"dimension 0 overflows float64 \(mean 0\.0, std inf"),  # only std overflows
    ([[0.0, 1.7e308], [0.0, 1.7e308]], r"dimension 1 overflows float64 \(mean inf"),  # the mean's sum overflows
])
def test_fit_normalizer_refuses_data_whose_scale_overflows(data, match):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # it warned of the overflow and returned std (or mean) inf
        with pytest.raises(ValueError, match=rf"fit_normalizer data: the scale of {match}"):
            normalizer.fit_normalizer(np.array(data), 1.0)


@pytest.mark.parametrize("floor", ["a", None, 1 + 1j, [[1.0], "x"]])
def test_fit_normalizer_names_a_floor_that_is_no_number(floor):
    with pytest.raises(ValueError, match=r"fit_normalizer floor: expected a (real )?numeric array, got"):
        normalizer.fit_normalizer(np.ones((3, 1)), floor)


def test_oracle_and_config_arguments_are_named_in_their_errors():
    with pytest.raises(ValueError, match=r"random_case: expected seed to be an integer >= 0, got -1"):
        oracle.random_case(seed=-1)
    with pytest.raises(ValueError, match=r"Config\.from_dict: expected a mapping of field names to values"):
        Config.from_dict([1, 2])
    with pytest.raises(ValueError, match=r"Config: unknown fields \[1, 'x'\]"):  # names of mixed types: no TypeError
        Config.from_dict({1: 2, "x": 3})
    expected = oracle.evaluate(oracle.random_case(0))
    for fn, args, name in [(oracle.compare, (expected, [1, 2]), "compare actual"),
                           (oracle.discrepancies, (expected, None), "discrepancies actual"),
                           (oracle.compare, ((1, 2), expected), "compare expected")]:
        with pytest.raises(ValueError, match=rf"^{name}: expected a mapping of output keys to arrays"):
            fn(*args)
    with pytest.raises(AssertionError, match="1 of 1 keys differ"):  # a real mismatch stays an AssertionError
        oracle.compare({"J": np.array(1.0)}, {"J": np.array(2.0)})


@pytest.mark.parametrize(("argv", "bad", "what"), [
    (["verify", "missing.npz"], "missing.npz", "an oracle case file"),
    (["verify", "."], ".", "an oracle case file"),  # a directory
    (["check", "missing.npz", "good.npz"], "missing.npz", "an oracle case file"),
    (["check", "good.npz", "missing.npz"], "missing.npz", "an .npz of output keys"),
])
def test_oracle_cli_names_an_unopenable_file_and_what_it_was_to_be(tmp_path, capsys, argv, bad, what):
    oracle.export(tmp_path / "good.npz", oracle.random_case(0, n=2, m=1, M=2, B=2, T=1, hidden=(3,), batch=2))
    assert oracle.main([argv[0], *(str(tmp_path / name) for name in argv[1:])]) == 2
    err = capsys.readouterr().err  # it was "error: [Errno 2] No such file or directory: ..."
    assert err.startswith(f"error: {tmp_path / bad}: cannot be read as {what} (") and "Errno" not in err, err
    assert err.count("\n") == 1, err

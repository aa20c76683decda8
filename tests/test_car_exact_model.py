"""examples/car_exact_model.py: the car's exact step as a particle, its VJP, and the continuation script."""

import dataclasses
import shutil

import numpy as np
import pytest
from dove_envs import sparse_mountain_car as car
from hypothesis import example, given
from hypothesis import strategies as st

import dove_ref.rollout
from dove_ref.runs import run
from dove_ref.tasks import TASKS
from tests.builders import load_example, seeds
from tests.gradcheck import H4, RTOL, assert_grad_close, fd_scale_floor, numerical_vjp
from tests.run_helpers import records, tiny_task


def exact():
    return load_example("car_exact_model")


def test_the_exact_step_is_the_envs_step_to_float32_rounding():
    rng = np.random.default_rng(0)
    s = np.stack([rng.uniform(car.MIN_POSITION, car.MAX_POSITION, 4000), rng.uniform(-0.07, 0.07, 4000)], -1)
    a = rng.uniform(-1.5, 1.5, (4000, 1))  # out-of-range actions too: both clip them
    s[:100] = [car.MIN_POSITION + 0.01, -0.05]  # into the left wall: v is set to 0
    s_next, r, _ = exact().exact_step(None, s[None], a[None])
    env_next = car.dynamics(s, a)
    assert np.abs(s_next[0] - env_next).max() < 2e-7
    assert np.all(s_next[0, :100, 1] == 0.0) and np.all(env_next[:100, 1] == 0.0)
    clear = np.abs(env_next[:, 0] - car.GOAL_POSITION) > 1e-6  # the indicator, away from rounding's reach
    assert np.abs(r[0] - car.reward(s, a))[clear].max() < 1e-8
    assert 0 < np.sum(r[0] > 0.5) < 4000  # both sides of the goal were drawn


@given(seed=seeds, M=st.integers(1, 3), B=st.integers(1, 6))
@example(seed=15878, M=1, B=1)  # da = -4.5e-5 against a pairing of order 1: 1.8e-6 off with h = 1e-6, two points
def test_the_exact_step_vjp_matches_central_differences_where_no_clip_applies(seed, M, B):
    rng = np.random.default_rng(seed)
    # |v + 0.0015 a - 0.0025 cos 3x| < 0.054 and -1.154 < x' < 0.354: no clip, no wall, no goal within 2 H4
    s = np.stack([rng.uniform(-1.1, 0.3, (M, B)), rng.uniform(-0.05, 0.05, (M, B))], -1)
    a = rng.uniform(-0.95, 0.95, (M, B, 1))
    ds, dr = rng.standard_normal((M, B, 2)), rng.standard_normal((M, B))
    step = exact().exact_step

    def pairing(s_, a_):
        s_next, r, _ = step(None, s_, a_)
        return np.sum(s_next * ds) + np.sum(r * dr)

    s_next, r, cache = step(None, s, a)
    d_s, d_a = exact().exact_step_input_backward(None, cache, ds, dr)
    floor = fd_scale_floor(ds, s_next) + fd_scale_floor(dr, r)  # what the stencil resolves of a pairing this size
    for name, analytic, vary in (("ds", d_s, lambda x: pairing(x, a)), ("da", d_a, lambda x: pairing(s, x))):
        numeric = numerical_vjp(vary, s if name == "ds" else a, np.array(1.0), h=H4, order=4)
        assert_grad_close(analytic, numeric, f"exact step {name}", RTOL, scale_floor=floor)


def test_the_exact_step_vjp_is_zero_through_a_clip_that_applied():
    step, back = exact().exact_step, exact().exact_step_input_backward
    ones = np.ones((1, 1, 2))
    # an action past the Box: no gradient to it (the env clips it too)
    _, da = back(None, step(None, np.array([[[-0.5, 0.0]]]), np.array([[[1.5]]]))[2], ones, np.ones((1, 1)))
    assert da[0, 0, 0] == 0.0
    # into the left wall: x' is clipped and v' set to 0, so nothing flows back from s'
    ds, da = back(None, step(None, np.array([[[-1.19, -0.05]]]), np.array([[[-1.0]]]))[2], ones, np.zeros((1, 1)))
    assert np.all(ds == 0.0) and da[0, 0, 0] == 0.0
    # at full speed the velocity clip applies: ds' reaches x only through x' = x + v'
    ds, da = back(None, step(None, np.array([[[-0.5, 0.07]]]), np.array([[[1.0]]]))[2], ones, np.zeros((1, 1)))
    assert ds[0, 0].tolist() == [1.0, 0.0] and da[0, 0, 0] == 0.0


def test_exact_models_swaps_the_rollouts_step_and_restores_it_on_an_error():
    originals = (dove_ref.rollout.model_step, dove_ref.rollout.model_predict,
                 dove_ref.rollout.model_step_input_backward)
    with pytest.raises(RuntimeError, match="inside"):
        with exact().exact_models():
            assert dove_ref.rollout.model_step is exact().exact_step
            raise RuntimeError("inside")
    assert (dove_ref.rollout.model_step, dove_ref.rollout.model_predict,
            dove_ref.rollout.model_step_input_backward) == originals


@pytest.fixture(scope="module")
def car_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("exact") / "run"
    tiny = tiny_task("sparse_mountain_car")
    # the tiny run barely moves from the start, so perturb_scale 30 for initial conditions that cross the left wall
    # moving left (a quarter of them), where the car's projection (v = 0) and a plain clip to the Box differ:
    # a continuation must project them as the run did
    task = dataclasses.replace(tiny, config=dataclasses.replace(tiny.config, perturb_scale=30.0),
                               project_states=TASKS["sparse_mountain_car"].project_states)
    run(task, task.config, out, quiet=True)
    return task, out


def test_the_script_continues_a_run_on_exact_particles_and_leaves_the_run_alone(car_run, tmp_path, capsys):
    _, out = car_run
    before = (out / "checkpoint.npz").read_bytes()
    exact().main([str(out), "--episodes", "2", "--set", "B=3", "--out", str(tmp_path / "continued")])
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == ["episode=4", "episode=5"]
    # identical particles: eta has no spread, so sigma = sqrt(eps_sigma) = 1e-4
    assert all(" sigma=0.0001 " in line for line in lines)
    assert (out / "checkpoint.npz").read_bytes() == before
    agent, steps = load_example("car_schedules").load_car_run(tmp_path / "continued")  # as car_schedules --value
    assert agent.episode == 5 and len(steps) == 5 and records(tmp_path / "continued")[:3] == records(out)
    saved = (tmp_path / "continued" / "checkpoint.npz").read_bytes()
    with pytest.raises(SystemExit):
        exact().main([str(out), "--episodes", "1", "--out", str(tmp_path / "continued")])
    assert "continued already holds checkpoint.npz and metrics.jsonl; expected a directory without them" in (
        capsys.readouterr().err)
    assert (tmp_path / "continued" / "checkpoint.npz").read_bytes() == saved


def test_learned_continues_as_plain_dove_bit_for_bit(car_run, tmp_path, capsys):
    task, out = car_run
    exact().main([str(out), "--episodes", "1", "--learned", "--out", str(tmp_path / "continued")])
    line = capsys.readouterr().out.split()
    resumed = tmp_path / "resumed"
    shutil.copytree(out, resumed)
    run(task, dataclasses.replace(task.config, K=4), resumed, resume=True, quiet=True)
    assert line[:2] == ["episode=4", f"goal_steps={records(resumed)[-1]['goal_steps']}"]
    with np.load(tmp_path / "continued" / "checkpoint.npz") as ours, np.load(resumed / "checkpoint.npz") as theirs:
        assert sorted(ours.files) == sorted(theirs.files)
        different = [key for key in ours.files if not np.array_equal(ours[key], theirs[key])]
    assert different == ["config"]  # K: the run's 3 here, 4 in the resumed run; every array is the same


def test_a_continuation_that_diverges_stops_with_the_message(car_run, tmp_path, capsys):
    _, out = car_run
    with pytest.raises(SystemExit) as stop:
        exact().main([str(out), "--episodes", "2", "--set", "divergence_factor=1e-9", "--out", str(tmp_path / "c")])
    assert stop.value.code == 1
    assert capsys.readouterr().out.startswith("stopped: policy objective J (eq. 6) = ")
    assert not (tmp_path / "c" / "checkpoint.npz").exists()


@pytest.mark.parametrize("argv", [["--episodes", "0"], ["--set", "bogus=1"], ["--out", "RUN"], [],
                                  ["--out", "RUN/checkpoint.npz/x"], ["--set", "B=3", "--set", "T=2"],
                                  ["--episodes", "1", "--episodes", "2"], ["--epi", "1"]])
def test_bad_arguments_are_usage_errors_before_anything_runs(car_run, tmp_path, argv, capsys):
    _, out = car_run
    before = (out / "checkpoint.npz").read_bytes()
    run_dir = out if argv else tmp_path  # [] : a directory without a run
    with pytest.raises(SystemExit) as stop:
        exact().main([str(run_dir), *[arg.replace("RUN", str(out)) for arg in argv]])
    assert stop.value.code == 2 and capsys.readouterr().out == ""
    assert (out / "checkpoint.npz").read_bytes() == before


@pytest.mark.parametrize("item, sets_it", [("K=20", "--episodes, which counts the episodes to continue"),
                                           ("seed=3", "the run (its checkpoint holds the RNG states)")])
def test_set_refuses_k_and_the_seed_naming_what_sets_them_here(car_run, item, sets_it, capsys):
    _, out = car_run
    with pytest.raises(SystemExit) as stop:
        exact().main([str(out), "--set", item])
    assert stop.value.code == 2
    assert f"--set {item}: {item.split('=')[0]} is set by {sets_it}, not --set" in capsys.readouterr().err


def test_the_exact_step_vjp_is_zero_through_the_right_walls_clip():
    """Past x = 0.6 the position is clipped: ds' reaches x only through the velocity, not through x' = x + v'."""
    step, back = exact().exact_step, exact().exact_step_input_backward
    s = np.array([[[0.59, 0.05]]])
    s_next, _, cache = step(None, s, np.array([[[1.0]]]))
    assert s_next[0, 0, 0] == car.MAX_POSITION
    ds, da = back(None, cache, np.ones((1, 1, 2)), np.zeros((1, 1)))
    assert ds[0, 0, 1] == 1.0
    assert ds[0, 0, 0] == pytest.approx(3 * car.HILL * np.sin(3 * 0.59), rel=1e-12)
    assert da[0, 0, 0] == pytest.approx(car.POWER, rel=1e-12)


def test_an_out_directory_holding_only_metrics_is_refused_and_left_alone(car_run, tmp_path, capsys):
    _, out = car_run
    target = tmp_path / "c"
    target.mkdir()
    (target / "metrics.jsonl").write_text("earlier\n")
    with pytest.raises(SystemExit) as stop:
        exact().main([str(out), "--episodes", "1", "--out", str(target)])
    assert stop.value.code == 2
    assert f"--out {target} already holds metrics.jsonl; expected a directory without them" in capsys.readouterr().err
    assert (target / "metrics.jsonl").read_text() == "earlier\n" and not (target / "checkpoint.npz").exists()


def test_out_as_the_run_directory_says_the_run_is_only_read(car_run, capsys):
    _, out = car_run
    with pytest.raises(SystemExit) as stop:
        exact().main([str(out), "--out", str(out)])
    assert stop.value.code == 2
    assert f"--out {out}: expected another directory than the run's, which is only read" in capsys.readouterr().err

"""Memory D, perturbed initial conditions, and model learning's data handling (batch orders, normaliser
floors, divergence)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dove_ref import ensemble
from dove_ref.adam import adam_init
from dove_ref.checks import DivergenceError
from dove_ref.config import Config
from dove_ref.memory import Memory, initial_states
from dove_ref.mlp import trainable_keys
from dove_ref.networks import init_model
from tests.builders import seeds


def filled(rng: np.random.Generator, k: int, n: int = 3, m: int = 2) -> Memory:
    return Memory.empty(n, m).add(
        rng.standard_normal((k, n)), rng.standard_normal((k, m)), rng.standard_normal((k, n)), rng.standard_normal(k)
    )


# --- Memory ------------------------------------------------------------------------------------------------


def test_add_returns_a_new_memory_and_leaves_the_old_one_unchanged():
    rng = np.random.default_rng(0)
    empty = Memory.empty(3, 2)
    one = filled(rng, 4)
    s, a, s_next, r = (rng.standard_normal(shape) for shape in [(2, 3), (2, 2), (2, 3), (2,)])
    two = one.add(s, a, s_next, r)
    assert len(empty) == 0 and empty.s.shape == (0, 3) and empty.a.shape == (0, 2)
    assert len(one) == 4 and len(two) == 6
    assert one.s.shape == (4, 3)
    np.testing.assert_array_equal(two.s[:4], one.s)
    np.testing.assert_array_equal(two.s[4:], s)
    np.testing.assert_array_equal(two.a[4:], a)
    np.testing.assert_array_equal(two.s_next[4:], s_next)
    np.testing.assert_array_equal(two.r[4:], r)
    assert two.dims == (3, 2)


def test_add_casts_float32_and_lists_to_float64():
    mem = Memory.empty(2, 1).add([np.float32([0.1, 0.2])], [[np.float32(0.5)]], np.float32([[0.3, 0.4]]), [1])
    assert all(x.dtype == np.float64 for x in mem)
    assert mem.s[0, 0] == np.float64(np.float32(0.1))


@pytest.mark.parametrize(
    ("field", "bad", "match"),
    [
        ("s", np.zeros((2, 4)), r"memory state s: expected shape \(2, 3\), got \(2, 4\)"),
        ("s", np.zeros(3), r"memory state s: expected shape \(2, 3\)"),
        ("a", np.zeros((2, 3)), r"memory action a: expected shape \(2, 2\), got \(2, 3\)"),
        ("a", np.zeros((3, 2)), r"memory action a: expected shape \(2, 2\)"),
        ("s_next", np.zeros((1, 3)), r"memory next state s_next: expected shape \(2, 3\), got \(1, 3\)"),
        ("r", np.zeros((2, 1)), r"memory reward r: expected shape \(\*,\), got \(2, 1\)"),
        ("r", np.zeros(()), r"memory reward r: expected shape \(\*,\), got \(\)"),
        ("r", np.zeros(3), r"memory state s: expected shape \(3, 3\), got \(2, 3\)"),  # k is taken from r
        ("s", np.array([[0.0, np.nan, 0.0], [0.0, 0.0, 0.0]]), r"memory state s: expected finite values, found 1"),
        ("a", np.array([[0.0, 0.0], [np.inf, 0.0]]), r"memory action a: expected finite values.*index \(1, 0\)"),
        ("s_next", np.full((2, 3), -np.inf), r"memory next state s_next: expected finite values, found 6"),
        ("r", np.array([0.0, np.nan]), r"memory reward r: expected finite values"),
        ("r", np.array([1e308, np.inf]), r"memory reward r: expected finite values"),
        ("s", "not a number", r"memory state s: expected a numeric array"),
    ],
)
def test_add_rejects_wrong_shapes_and_non_finite_values(field, bad, match):
    good = {"s": np.zeros((2, 3)), "a": np.zeros((2, 2)), "s_next": np.zeros((2, 3)), "r": np.zeros(2)}
    memory = Memory.empty(3, 2)
    with pytest.raises(ValueError, match=match):
        memory.add(**{**good, field: bad})


# --- initial conditions ----------------------------------------------------------------------------------


@given(seed=seeds, k=st.integers(1, 10), batch=st.integers(1, 6))
def test_initial_states_shape_and_unperturbed_states_come_from_memory(seed, k, batch):
    rng = np.random.default_rng(seed)
    memory = filled(rng, k)
    floor = np.full(3, 0.05)
    s0 = initial_states(memory, rng, batch, 1.0, floor)
    assert s0.shape == (batch, 3) and s0.dtype == np.float64
    exact = initial_states(memory, rng, batch, 0.0, floor)  # perturb_scale 0: states of D
    assert all(any(np.array_equal(x, s) for s in memory.s) for x in exact)


def test_initial_states_are_reproducible_from_the_rng():
    memory = filled(np.random.default_rng(0), 5)
    a = initial_states(memory, np.random.default_rng(3), 8, 1.0, np.full(3, 0.1))
    b = initial_states(memory, np.random.default_rng(3), 8, 1.0, np.full(3, 0.1))
    np.testing.assert_array_equal(a, b)


def test_one_repeated_state_still_gives_a_spread_of_perturb_scale_times_floor():
    """A first episode at rest: memory holds one state, std(D) = 0; s0 = s + perturb_scale * floor * xi."""
    state = np.array([0.5, -1.0, 2.0])
    k = 20
    memory = Memory.empty(3, 1).add(np.tile(state, (k, 1)), np.zeros((k, 1)), np.tile(state, (k, 1)), np.zeros(k))
    floor = np.array([0.05, 0.4, 0.01])
    s0 = initial_states(memory, np.random.default_rng(0), 20000, 2.0, floor)
    # 20000 samples: the std estimate is within ~1% (3 sigma of its sampling error = 3 / sqrt(2 * 20000))
    np.testing.assert_allclose(s0.std(axis=0), 2.0 * floor, rtol=0.015)
    np.testing.assert_allclose(s0.mean(axis=0), state, atol=4 * 2.0 * floor.max() / np.sqrt(20000))
    assert np.all(s0.std(axis=0) > 0)


def test_spread_of_a_varied_memory_is_its_own_std():
    rng = np.random.default_rng(1)
    memory = Memory.empty(1, 1).add(np.array([[0.0], [10.0]]), np.zeros((2, 1)), np.zeros((2, 1)), np.zeros(2))
    s0 = initial_states(memory, rng, 20000, 0.1, np.array([1e-3]))  # std(D) = 5 > floor
    offsets = s0[:, 0] - np.where(s0[:, 0] > 5.0, 10.0, 0.0)
    np.testing.assert_allclose(offsets.std(), 0.1 * 5.0, rtol=0.015)


@given(seed=seeds, k=st.integers(1, 10), batch=st.integers(1, 8), unperturbed=st.integers(0, 8))
def test_a_cap_and_unperturbed_rows_change_only_what_they_name(seed, k, batch, unperturbed):
    """The first `unperturbed` rows are states of D, the others the uncapped draw's own states, with the
    noise std at most `cap`: capping and unperturbed rows draw from the RNG as the plain draw does."""
    unperturbed = min(unperturbed, batch)
    memory = filled(np.random.default_rng(seed), k)
    floor, cap = np.full(3, 0.05), np.array([np.inf, 0.3, 1e-3])
    plain = initial_states(memory, np.random.default_rng(seed + 1), batch, 2.0, floor)
    s0 = initial_states(memory, np.random.default_rng(seed + 1), batch, 2.0, floor, cap, unperturbed)
    rng = np.random.default_rng(seed + 1)
    idx = rng.integers(k, size=batch)
    noise = rng.standard_normal((batch, 3))
    np.testing.assert_array_equal(plain, memory.s[idx] + 2.0 * np.maximum(memory.s.std(axis=0), floor) * noise)
    np.testing.assert_array_equal(s0[:unperturbed], memory.s[idx[:unperturbed]])
    rest = slice(unperturbed, batch)
    np.testing.assert_array_equal(s0[rest, 0], plain[rest, 0])  # cap inf: the uncapped draw
    std = np.minimum(2.0 * np.maximum(memory.s.std(axis=0), floor), cap)
    np.testing.assert_array_equal(s0[rest], memory.s[idx[rest]] + std * noise[rest])
    assert std[2] == 1e-3 and std[0] >= 0.1  # the cap binds where it is below 2 x the floor, and only there


def test_more_unperturbed_rows_than_the_batch_is_a_clear_error():
    with pytest.raises(ValueError, match=r"unperturbed must be in \[0, 4\] rows, got 5"):
        initial_states(filled(np.random.default_rng(0), 3), np.random.default_rng(0), 4, 1.0, np.ones(3),
                       unperturbed=5)


def test_initial_states_from_an_empty_memory_is_a_clear_error():
    with pytest.raises(ValueError, match="memory is empty"):
        initial_states(Memory.empty(2, 1), np.random.default_rng(0), 4, 1.0, np.ones(2))


# --- model learning: batch orders, normaliser floors, divergence -------------------------------------------------


@given(seed=seeds, size=st.integers(1, 20), steps=st.integers(1, 10), batch=st.integers(1, 25))
def test_minibatch_indices_are_consecutive_permutations(seed, size, steps, batch):
    """Each epoch is the next permutation of the stream, not one order repeated every epoch."""
    idx = ensemble.minibatch_indices(np.random.default_rng(seed), size, steps, batch)
    assert idx.shape == (steps, batch) and idx.dtype.kind == "i"
    flat = idx.ravel()
    stream = np.random.default_rng(seed)
    for start in range(0, flat.size, size):
        epoch = flat[start : start + size]
        np.testing.assert_array_equal(epoch, stream.permutation(size)[: epoch.size])  # the last may be partial


def test_two_streams_give_different_orders():
    seqs = np.random.SeedSequence(0).spawn(2)
    a = ensemble.minibatch_indices(np.random.default_rng(seqs[0]), 50, 10, 8)
    b = ensemble.minibatch_indices(np.random.default_rng(seqs[1]), 50, 10, 8)
    assert not np.array_equal(a, b)


def _spy_memory(D: int, n: int = 2, m: int = 1) -> Memory:
    """Memory whose transition k has s[k, 0] = k, so a batch of states reveals its indices."""
    s = np.zeros((D, n))
    s[:, 0] = np.arange(D)
    rng = np.random.default_rng(0)
    a, r = rng.standard_normal((D, m)), rng.standard_normal(D)
    return Memory.empty(n, m).add(s, a, s + rng.standard_normal((D, n)), r)


def _fit(memory, member_rngs, steps, batch_size, M, monkeypatch):
    cfg = Config(M=M, model_hidden=(4,))
    model = init_model(np.random.default_rng(0), 2, 1, cfg)
    seen = []
    real_loss = ensemble.model_loss

    def spy(model_, s, a, s_next, r):
        seen.append(np.rint(s[..., 0]).astype(int))  # (M, batch) indices into memory
        return real_loss(model_, s, a, s_next, r)

    monkeypatch.setattr(ensemble, "model_loss", spy)
    model, _, losses = ensemble.fit_model(
        model, adam_init(model, trainable_keys(model)), memory, member_rngs, steps=steps, batch_size=batch_size,
        lr=1e-3, input_floor=np.full(3, 0.1), target_floor=np.full(3, 0.05), adam={},
    )
    return np.stack(seen), losses  # (steps, M, batch)


def test_fit_model_gives_every_particle_its_own_batch_order(monkeypatch):
    D, steps, batch, M = 10, 6, 4, 3
    memory = _spy_memory(D)
    streams = np.random.SeedSequence(42).spawn(M)
    seen, losses = _fit(memory, [np.random.default_rng(s) for s in streams], steps, batch, M, monkeypatch)
    assert seen.shape == (steps, M, batch) and losses.shape == (steps,) and np.all(np.isfinite(losses))
    orders = [seen[:, i, :].ravel() for i in range(M)]
    for i in range(M):  # each particle follows its own stream's consecutive permutations
        expected = ensemble.minibatch_indices(np.random.default_rng(streams[i]), D, steps, batch).ravel()
        np.testing.assert_array_equal(orders[i], expected)
        np.testing.assert_array_equal(np.sort(orders[i][:D]), np.arange(D))
    for i in range(M):
        for j in range(i + 1, M):
            assert not np.array_equal(orders[i], orders[j]), f"particles {i} and {j} share a batch order"


def test_fit_model_batch_is_capped_by_the_memory_size(monkeypatch):
    memory = _spy_memory(3)
    seen, _ = _fit(memory, [np.random.default_rng(i) for i in range(2)], 4, 256, 2, monkeypatch)
    assert seen.shape == (4, 2, 3)
    for step in seen:
        for batch in step:
            np.testing.assert_array_equal(np.sort(batch), np.arange(3))


def test_refit_normalizers_floors_a_memory_of_one_repeated_transition():
    """Every transition identical (an episode at rest): std 0 everywhere, so every std is its floor."""
    k = 7
    memory = Memory.empty(2, 1).add(np.ones((k, 2)), np.zeros((k, 1)), np.ones((k, 2)), np.zeros(k))
    model = init_model(np.random.default_rng(0), 2, 1, Config(M=2, model_hidden=(4,)))
    input_floor, target_floor = np.array([0.1, 0.2, 0.3]), np.array([0.05, 0.06, 0.07])
    model = ensemble.refit_normalizers(model, memory, input_floor, target_floor)
    np.testing.assert_array_equal(model["in_std"], input_floor)
    np.testing.assert_array_equal(model["out_std"], target_floor)
    np.testing.assert_array_equal(model["in_mean"], [1.0, 1.0, 0.0])
    np.testing.assert_array_equal(model["out_mean"], [0.0, 0.0, 0.0])


def test_fit_model_reduces_the_loss_on_a_learnable_dataset():
    rng = np.random.default_rng(0)
    D = 64
    s, a = rng.standard_normal((D, 2)), rng.standard_normal((D, 1))
    s_next = s + 0.5 * a - 0.2 * s
    memory = Memory.empty(2, 1).add(s, a, s_next, s[:, 0] - a[:, 0])
    cfg = Config(M=2, model_hidden=(16,))
    model = init_model(rng, 2, 1, cfg)
    _, _, losses = ensemble.fit_model(
        model, adam_init(model, trainable_keys(model)), memory, [np.random.default_rng(i) for i in range(2)],
        steps=200, batch_size=16, lr=1e-2, input_floor=np.full(3, 0.1), target_floor=np.full(3, 0.05), adam={},
    )
    assert losses[-20:].mean() < 0.1 * losses[:5].mean()


def test_fit_model_stops_with_an_error_naming_the_model_loss():
    """Rewards of 1e308 are finite, so memory accepts them; their mean and the loss overflow."""
    k = 6
    memory = Memory.empty(1, 1).add(np.zeros((k, 1)), np.zeros((k, 1)), np.zeros((k, 1)), np.full(k, 1e308))
    model = init_model(np.random.default_rng(0), 1, 1, Config(M=2, model_hidden=(4,)))
    diverges = pytest.raises(DivergenceError, match=r"model loss.*model step 0")
    with np.errstate(over="ignore", invalid="ignore"), diverges:
        ensemble.fit_model(
            model, adam_init(model, trainable_keys(model)), memory, [np.random.default_rng(i) for i in range(2)],
            steps=3, batch_size=4, lr=1e-3, input_floor=np.full(2, 0.1), target_floor=np.full(2, 0.05), adam={},
        )


def test_refit_normalizers_fits_the_state_change_and_the_reward():
    """The model's output normaliser is fitted to its targets s' - s and r (g_i predicts the change), not s - s'."""
    rng = np.random.default_rng(0)
    s, a = rng.standard_normal((50, 2)), rng.standard_normal((50, 1))
    d, r = rng.standard_normal((50, 2)) + np.array([3.0, -2.0]), rng.standard_normal(50) + 5.0
    memory = Memory.empty(2, 1).add(s, a, s + d, r)
    model = init_model(rng, 2, 1, Config(M=2, model_hidden=(4,)))
    model = ensemble.refit_normalizers(model, memory, np.full(3, 1e-6), np.full(3, 1e-6))
    np.testing.assert_allclose(model["out_mean"], np.append((s + d - s).mean(axis=0), r.mean()), rtol=1e-12)
    np.testing.assert_allclose(model["out_std"], np.append((s + d - s).std(axis=0), r.std()), rtol=1e-12)
    np.testing.assert_allclose(model["in_mean"], np.concatenate([s, a], axis=1).mean(axis=0), rtol=1e-12)


def test_minibatch_indices_draw_only_the_permutations_they_use():
    """An unused epoch would change every later episode's batches: the stream goes on where the last one left it."""
    rng, stream = np.random.default_rng(0), np.random.default_rng(0)
    ensemble.minibatch_indices(rng, 10, 5, 4)  # 20 indices: exactly two epochs
    stream.permutation(10), stream.permutation(10)
    np.testing.assert_array_equal(rng.permutation(10), stream.permutation(10))


# the docstring and the error message promise floors >= 0: a zero floor adds no spread
def test_a_zero_floor_is_accepted_and_a_memory_at_rest_then_gives_its_own_state():
    state = np.array([0.5, -1.0, 2.0])
    memory = Memory.empty(3, 1).add(np.tile(state, (4, 1)), np.zeros((4, 1)), np.tile(state, (4, 1)), np.zeros(4))
    s0 = initial_states(memory, np.random.default_rng(0), 6, 2.0, 0.0)  # std(D) = 0 and no floor: no spread
    np.testing.assert_array_equal(s0, np.tile(state, (6, 1)))
    varied = Memory.empty(1, 1).add(np.array([[0.0], [10.0]]), np.zeros((2, 1)), np.zeros((2, 1)), np.zeros(2))
    a = initial_states(varied, np.random.default_rng(1), 5, 0.1, np.zeros(1))  # the floor below std(D) = 5: unused
    b = initial_states(varied, np.random.default_rng(1), 5, 0.1, np.full(1, 1e-3))
    np.testing.assert_array_equal(a, b)

"""DOVE's networks and its UCB rollout (eqs. 2-5) in PyTorch: float64 tensors, autograd for the gradients.

Shared by the two PyTorch twins of dove-ref: `torch_oracle.py` (the independent check of the oracle
contract) and `benchmark_torch.py` (the benchmark's PyTorch step). Written from the README's "Use as an
oracle" section, with none of dove_ref's mathematics. torch is no dependency of dove-ref. A module for those
two scripts to import, not a script to run.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

try:
    import torch
    import torch.nn.functional as F
except ImportError as err:  # torch is no dependency of dove-ref
    raise SystemExit(f"{err}: this script needs PyTorch, which dove-ref does not depend on: pip install torch") from err

ACTIVATIONS: dict[str, Callable[[torch.Tensor], torch.Tensor]] = {
    "tanh": torch.tanh,
    "swish": F.silu,  # z sigmoid(z)
    "softplus": lambda z: torch.logaddexp(torch.zeros_like(z), z),  # not F.softplus: it has a threshold
    "relu": torch.relu,
    "identity": lambda z: z,
}


class Net:
    """One network: weights W_i (d_i, d_{i+1}) or (M, d_i, d_{i+1}), applied as h @ W + b, between the
    input normalisation (x - in_mean) / in_std and the output out_mean + out_std g(z).

    `params` has the keys of a dove_ref `Params` dict (W0, b0, ..., in_mean, in_std, out_mean, out_std,
    hidden_activation, output_activation). W_i and b_i become leaf tensors, with requires_grad if
    `trainable`; the other arrays are constants."""

    def __init__(self, params: Mapping[str, np.ndarray], trainable: bool = True):
        def tensor(key: str) -> torch.Tensor:
            return torch.tensor(params[key], dtype=torch.float64)

        self.layers = sum(1 for key in params if key[0] == "W" and key[1:].isdigit())
        self.keys = [f"{p}{i}" for i in range(self.layers) for p in "Wb"]
        self.params = {key: tensor(key).requires_grad_(trainable) for key in self.keys}
        self.in_mean, self.in_std = tensor("in_mean"), tensor("in_std")
        self.out_mean, self.out_std = tensor("out_mean"), tensor("out_std")
        self.f = ACTIVATIONS[str(params["hidden_activation"])]
        self.g_out = ACTIVATIONS[str(params["output_activation"])]

    @classmethod
    def from_case(cls, case: Mapping[str, np.ndarray], name: str) -> Net:
        """The network `name` ('policy', 'model' or 'value') of an oracle case (keys 'name/W0', ...)."""
        prefix = f"{name}/"
        return cls({key.removeprefix(prefix): v for key, v in case.items() if key.startswith(prefix)})

    def parameters(self) -> list[torch.Tensor]:
        """W0, b0, W1, b1, ...: in the order of `keys`."""
        return list(self.params.values())

    def pre_output(self, x: torch.Tensor) -> torch.Tensor:
        """z_k: the last layer's pre-activation."""
        h = (x - self.in_mean) / self.in_std
        for i in range(self.layers - 1):
            h = self.f(h @ self.params[f"W{i}"] + self.params[f"b{i}"])
        k = self.layers - 1
        return h @ self.params[f"W{k}"] + self.params[f"b{k}"]

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        return self.out_mean + self.out_std * self.g_out(self.pre_output(x))


def ucb_rollout(policy: Net, model: Net, value: Net, s0: torch.Tensor, *, T: int, gamma: float, beta: float,
                eps_sigma: float) -> dict[str, torch.Tensor]:
    """eta (M, B) of eq. (3), every member starting at s0 (B, n); mu and sigma (B,) of eq. (4), eps_sigma added
    under sigma's square root; ucb (B,) of eq. (5)."""
    M, n = model.params["W0"].shape[0], s0.shape[1]
    s = s0.expand(M, *s0.shape)
    eta = torch.zeros(s.shape[:2], dtype=torch.float64)
    for t in range(T):
        a = policy(s)
        y = model(torch.cat([s, a], dim=-1))
        s, r = s + y[..., :n], y[..., n]
        eta = eta + gamma**t * r
    eta = eta + gamma**T * value(s)[..., 0]
    mu = eta.mean(dim=0)
    sigma = torch.sqrt(((eta - mu) ** 2).mean(dim=0) + eps_sigma)
    return {"eta": eta, "mu": mu, "sigma": sigma, "ucb": mu + beta * sigma}


def squash_penalty(policy: Net, s0: torch.Tensor, weight: float) -> torch.Tensor:
    """P = weight * mean(z^2), z the policy's pre-tanh output at s0 (B, n): Config.squash_penalty (ours)."""
    return weight * (policy.pre_output(s0) ** 2).mean()

"""The thesis' two-layer perceptron and its training by Levenberg-Marquardt (thesis 4.8).

Each net takes standardised inputs, has ``HIDDEN`` sigmoid units and one
linear output (the standardised outcome), and is trained on the MSE as
MATLAB ``trainlm`` trains: a damped Gauss-Newton step on the full Jacobian
with the damping ``mu`` raised until the error falls, a 70/15/15
train/validation/test split and early stopping after ``MAX_FAIL``
validation rises (the best validation weights are kept).

The nets are tiny (at most ~200 weights), so the Jacobian is computed
analytically with torch in float64 and each step is one small linear solve.
torch is imported by training alone; a trained :class:`Net` runs on numpy.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import torch

HIDDEN = 10
MAX_EPOCHS = 1000
MAX_FAIL = 6
MU_START, MU_DEC, MU_INC, MU_MAX = 1e-3, 0.1, 10.0, 1e10
SPLIT = (0.70, 0.15, 0.15)


@dataclass(frozen=True)
class Net:
    """One trained MLP: ``w1`` (hidden, n_in), ``b1`` (hidden,), ``w2`` (hidden,), ``b2`` (scalar)."""

    w1: np.ndarray
    b1: np.ndarray
    w2: np.ndarray
    b2: float

    def forward(self, z: np.ndarray) -> np.ndarray:
        """Standardised output for standardised inputs ``z`` (n, n_in)."""
        return _sigmoid(z @ self.w1.T + self.b1) @ self.w2 + self.b2


def _sigmoid(a):
    with np.errstate(over="ignore"):  # exp(-a) overflows to inf for a far below 0, and 1 / inf is the 0 wanted
        return 1.0 / (1.0 + np.exp(-a))


def split_indices(n: int, seed: int = 0, fractions: tuple[float, float, float] = SPLIT):
    """Train, validation and test row indices: a seeded permutation cut 70/15/15."""
    order = np.random.default_rng(seed).permutation(n)
    n_train = int(round(fractions[0] * n))
    n_val = int(round(fractions[1] * n))
    return order[:n_train], order[n_train:n_train + n_val], order[n_train + n_val:]


def _init(n_in: int, hidden: int, rng: np.random.Generator) -> np.ndarray:
    """Nguyen-Widrow-like start: hidden units spread over the standardised input range."""
    w1 = rng.uniform(-1, 1, (hidden, n_in))
    w1 *= 0.7 * hidden ** (1.0 / n_in) / np.linalg.norm(w1, axis=1, keepdims=True)
    b1 = rng.uniform(-1, 1, hidden) * np.linalg.norm(w1, axis=1)
    w2 = rng.uniform(-0.5, 0.5, hidden)
    return np.concatenate([w1.ravel(), b1, w2, [0.0]])


def _unpack(theta: torch.Tensor, n_in: int):
    hidden = (len(theta) - 1) // (n_in + 2)
    k = hidden * n_in
    return (theta[:k].reshape(hidden, n_in), theta[k:k + hidden], theta[k + hidden:k + 2 * hidden],
            theta[k + 2 * hidden])


def _forward(theta: torch.Tensor, z: torch.Tensor, n_in: int) -> torch.Tensor:
    import torch

    w1, b1, w2, b2 = _unpack(theta, n_in)
    return torch.sigmoid(z @ w1.T + b1) @ w2 + b2


def _jacobian(theta: torch.Tensor, z: torch.Tensor, n_in: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Outputs (n,) and their Jacobian (n, n_params) with respect to theta, analytically."""
    import torch

    w1, b1, w2, b2 = _unpack(theta, n_in)
    h = torch.sigmoid(z @ w1.T + b1)
    dh = h * (1 - h) * w2  # d out / d pre-activation
    jac = torch.cat([(dh[:, :, None] * z[:, None, :]).reshape(len(z), -1), dh, h,
                     torch.ones(len(z), 1, dtype=z.dtype)], dim=1)
    return h @ w2 + b2, jac


def train_net(z_train: np.ndarray, y_train: np.ndarray, z_val: np.ndarray, y_val: np.ndarray,
              seed: int, hidden: int = HIDDEN) -> tuple[Net, dict]:
    """One net by Levenberg-Marquardt with early stopping on validation MSE (standardised data)."""
    import torch

    n_in = z_train.shape[1]
    zt, yt = torch.as_tensor(z_train, dtype=torch.float64), torch.as_tensor(y_train, dtype=torch.float64)
    zv, yv = torch.as_tensor(z_val, dtype=torch.float64), torch.as_tensor(y_val, dtype=torch.float64)
    theta = torch.as_tensor(_init(n_in, hidden, np.random.default_rng(seed)), dtype=torch.float64)
    eye = torch.eye(len(theta), dtype=torch.float64)
    mu = MU_START
    out, jac = _jacobian(theta, zt, n_in)
    error = float(((out - yt) ** 2).sum())
    best_val, best_theta, fails, epoch = float(((_forward(theta, zv, n_in) - yv) ** 2).mean()), theta, 0, 0
    stop = "max epochs"
    for epoch in range(1, MAX_EPOCHS + 1):
        residual = out - yt
        jtj, jtr = jac.T @ jac, jac.T @ residual
        if float(jtr.abs().max()) < 1e-9:
            stop = "min gradient"
            break
        while mu <= MU_MAX:
            step = torch.linalg.solve(jtj + mu * eye, jtr)
            candidate = theta - step
            new_out, new_jac = _jacobian(candidate, zt, n_in)
            new_error = float(((new_out - yt) ** 2).sum())
            if new_error < error:
                theta, out, jac, error = candidate, new_out, new_jac, new_error
                mu *= MU_DEC
                break
            mu *= MU_INC
        else:
            stop = "max mu"
            break
        val = float(((_forward(theta, zv, n_in) - yv) ** 2).mean()) if len(zv) else error
        if val < best_val:
            best_val, best_theta, fails = val, theta, 0
        else:
            fails += 1
            if fails >= MAX_FAIL:
                stop = "validation stop"
                break
    w1, b1, w2, b2 = (t.numpy().copy() for t in _unpack(best_theta, n_in))
    return Net(w1, b1, w2, float(b2)), {"epochs": epoch, "stop": stop, "val_mse_std": best_val}

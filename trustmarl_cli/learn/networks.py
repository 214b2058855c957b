"""Networks shared by the four learners: the LSTM encoder (Eqs 15-16), the hybrid action heads
(Section 3.1.2) and the centralized critics (CTDE).

One encoder, one use in training and acting: `Encoder.forward(window [B, k, D], valid [B, k])` runs
the cell from a zero state over the last k decisions (Eq 15's o_i^{t-k:t}, a sliding history),
short histories LEFT-padded; padded steps leave the state at zero, so a window that starts at a
vehicle's first decision encodes as the cell stepped over its decisions so far. The learner's
updates encode replay windows (replay.py), the trainer's acting and the controllers' inference
(policy.py, in numpy) encode the same windows kept per agent (window.py): the policy acts on what
it was trained on. `Encoder.step` is one cell step (tests).

Lateral action indices: 0 keep, 1 left, 2 right; masked actions get -inf logits. The longitudinal
action is a = squash(u) = lo + (tanh(u) + 1)/2 (hi - lo) = mid + half tanh(u) over the config's range
[lo, hi] = [accel_min, accel_max], u ~ N(μ, σ) (squashed Gaussian) or u = μ (deterministic).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from trustmarl_cli.learn.config import N_LATERAL

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0  # bounds of the Gaussian head's log σ (CleanRL's SAC) [-]
_TANH_EPS = 1e-6  # keeps log(1 - tanh²) finite [-]
_LOG_2PI = math.log(2.0 * math.pi)
N_ACTION_FEATURES = N_LATERAL + 1  # one-hot lateral + a_long rescaled to [-1, 1]

State = tuple[torch.Tensor, torch.Tensor]  # (h, c), each [n, H]


class Encoder(nn.Module):
    """h_i^t = LSTM_θ(o_i^{t-k:t}) (Eq 15), as one LSTMCell."""

    def __init__(self, obs_dim: int, hidden: int):
        super().__init__()
        self.hidden = hidden
        self.cell = nn.LSTMCell(obs_dim, hidden)

    def zero_state(self, n: int) -> State:
        zeros = torch.zeros(n, self.hidden)
        return zeros, zeros.clone()

    def step(self, obs: torch.Tensor, state: State) -> State:
        """One decision step for n agents: (h, c) -> (h', c')."""
        return self.cell(obs, state)

    def forward(self, window: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        """Encode left-padded windows [B, k, D] (valid [B, k], True on real steps) -> h [B, H].

        Leading steps that are padding in every window are skipped: they would leave the state at zero.
        """
        h, c = self.zero_state(window.shape[0])
        real = valid.any(0)
        first = int(real.to(torch.int8).argmax()) if bool(real.any()) else window.shape[1]
        for t in range(first, window.shape[1]):
            h_new, c_new = self.cell(window[:, t], (h, c))
            keep = valid[:, t : t + 1]
            h, c = torch.where(keep, h_new, h), torch.where(keep, c_new, c)
        return h


def mlp(n_in: int, hidden: int, n_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(n_in, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(),
                         nn.Linear(hidden, n_out))


class Actor(nn.Module):
    """π(a | h) (Eq 16): encoder, then lateral logits (3), Gaussian mean and log σ of u."""

    def __init__(self, obs_dim: int, hidden: int):
        super().__init__()
        self.encoder = Encoder(obs_dim, hidden)
        self.head = mlp(hidden, hidden, N_LATERAL + 2)

    def heads(self, h: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(masked lateral logits [B, 3], mean of u [B], log σ of u [B])."""
        out = self.head(h)
        logits = out[:, :N_LATERAL].masked_fill(~mask, -math.inf)
        log_std = out[:, N_LATERAL + 1].clamp(LOG_STD_MIN, LOG_STD_MAX)
        return logits, out[:, N_LATERAL], log_std

    def forward(self, window: torch.Tensor, valid: torch.Tensor, mask: torch.Tensor):
        return self.heads(self.encoder(window, valid), mask)


# --- the hybrid action distribution --------------------------------------------------------------

def categorical(logits: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(probabilities, log-probabilities) of masked logits; masked entries: p = 0, log p = -inf."""
    return F.softmax(logits, dim=-1), F.log_softmax(logits, dim=-1)


def finite_log_probs(log_probs: torch.Tensor) -> torch.Tensor:
    """log p with the masked (-inf) entries set to 0, so that p log p and its gradient are 0 there
    (a torch.where over p * log p would still back-propagate 0 * inf = NaN)."""
    return log_probs.masked_fill(torch.isinf(log_probs), 0.0)


def categorical_entropy(probs: torch.Tensor, log_probs: torch.Tensor) -> torch.Tensor:
    """-Σ p log p over the allowed actions [B]."""
    return -(probs * finite_log_probs(log_probs)).sum(-1)


def sample_lateral(logits: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
    """One draw per row from the masked categorical (inverse CDF on a uniform) [B] int64."""
    probs = F.softmax(logits, dim=-1)
    u = torch.rand(probs.shape[0], 1, generator=generator)
    idx = (probs.cumsum(-1) < u).sum(-1)
    # Round-off can push idx past the last allowed action: fall back to the most likely one.
    allowed = torch.gather(probs, 1, idx.clamp(max=N_LATERAL - 1).unsqueeze(1)).squeeze(1) > 0
    return torch.where((idx < N_LATERAL) & allowed, idx, probs.argmax(-1))


def gumbel_softmax_hard(logits: torch.Tensor, temperature: float, generator: torch.Generator | None):
    """Straight-through Gumbel-softmax (Jang 2017), used by MADDPG for the lateral action:
    one-hot forward, soft gradient backward [B, 3]. Masked logits stay at probability 0."""
    u = torch.rand(logits.shape, generator=generator).clamp(1e-10, 1.0 - 1e-7)
    soft = F.softmax((logits - torch.log(-torch.log(u))) / temperature, dim=-1)
    hard = F.one_hot(soft.argmax(-1), N_LATERAL).to(soft.dtype)
    return hard + soft - soft.detach()


AccelRange = tuple[float, float]  # (lo, hi) of the longitudinal action [m/s^2] (LearnerConfig.accel_range)


def squash(u, accel_range: AccelRange):
    """a = lo + (tanh(u) + 1)/2 (hi - lo) = mid + half tanh(u): tanh's [-1, 1] onto [lo, hi] (torch or numpy)."""
    lo, hi = accel_range
    return 0.5 * (hi + lo) + 0.5 * (hi - lo) * (torch.tanh(u) if isinstance(u, torch.Tensor) else np.tanh(u))


def rescale(accel: torch.Tensor, accel_range: AccelRange) -> torch.Tensor:
    """(a - mid) / half: an acceleration of [lo, hi] as a value of [-1, 1] (the critics' action input)."""
    lo, hi = accel_range
    return (accel - 0.5 * (hi + lo)) / (0.5 * (hi - lo))


def neutral_u(accel_range: AccelRange) -> float:
    """The u with squash(u) = 0 m/s^2 (0 when 0 is not strictly inside the range)."""
    lo, hi = accel_range
    return math.atanh(-(hi + lo) / (hi - lo)) if lo < 0.0 < hi else 0.0


def squashed_log_prob(mean: torch.Tensor, log_std: torch.Tensor, u: torch.Tensor,
                      accel_range: AccelRange) -> torch.Tensor:
    """log π(a) of a = squash(u), u ~ N(mean, σ): Gaussian log-density minus log|da/du| [B],
    da/du = half (1 - tanh²)."""
    half = 0.5 * (accel_range[1] - accel_range[0])
    gauss = -0.5 * (((u - mean) / log_std.exp()) ** 2 + 2.0 * log_std + _LOG_2PI)
    return gauss - torch.log(half * (1.0 - torch.tanh(u) ** 2) + _TANH_EPS)


def sample_squashed(mean: torch.Tensor, log_std: torch.Tensor, accel_range: AccelRange,
                    generator: torch.Generator | None):
    """Reparameterized draw: (a [B] in [lo, hi], u [B], log π(a) [B])."""
    u = mean + log_std.exp() * torch.randn(mean.shape, generator=generator)
    return squash(u, accel_range), u, squashed_log_prob(mean, log_std, u, accel_range)


def gaussian_entropy(log_std: torch.Tensor) -> torch.Tensor:
    """Entropy of N(μ, σ) of the pre-squash u [B] (the PPO/A2C bonus)."""
    return 0.5 * (1.0 + _LOG_2PI) + log_std


# --- centralized critics ---------------------------------------------------------------------------

class NeighbourPool(nn.Module):
    """Embeds each of M padded neighbours and pools them: [masked mean, masked max] [B, 2H].
    An agent without neighbours pools to zeros."""

    def __init__(self, n_in: int, hidden: int):
        super().__init__()
        self.embed = nn.Sequential(nn.Linear(n_in, hidden), nn.ReLU())

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        e = self.embed(x)  # [B, M, H]
        m = mask.unsqueeze(-1)
        count = m.sum(1).clamp(min=1)
        mean = (e * m).sum(1) / count
        biggest = e.masked_fill(~m, -math.inf).max(1).values
        return torch.cat([mean, torch.where(m.any(1), biggest, torch.zeros_like(biggest))], dim=-1)


def action_features(lateral: torch.Tensor, accel: torch.Tensor, accel_range: AccelRange) -> torch.Tensor:
    """[..., 4]: one-hot lateral index and a_long rescaled to [-1, 1] (`rescale`; a / a_max when symmetric)."""
    return torch.cat([F.one_hot(lateral.clamp(min=0), N_LATERAL).to(accel.dtype),
                      rescale(accel, accel_range).unsqueeze(-1)], dim=-1)


class QCritic(nn.Module):
    """Q(o_i history, a_long, neighbours' o_j and a_j) -> one Q per lateral action [B, 3].

    features() runs the encoder and the pooling (action-independent), head() adds a_long.
    """

    def __init__(self, obs_dim: int, hidden: int, accel_range: AccelRange):
        super().__init__()
        self.accel_range = accel_range
        self.encoder = Encoder(obs_dim, hidden)
        self.pool = NeighbourPool(obs_dim + N_ACTION_FEATURES, hidden)
        self.q = mlp(3 * hidden + 1, hidden, N_LATERAL)

    def features(self, window, valid, nb_obs, nb_lateral, nb_accel, nb_mask) -> torch.Tensor:
        nb = torch.cat([nb_obs, action_features(nb_lateral, nb_accel, self.accel_range)], dim=-1)
        return torch.cat([self.encoder(window, valid), self.pool(nb, nb_mask)], dim=-1)

    def head(self, features: torch.Tensor, accel: torch.Tensor) -> torch.Tensor:
        return self.q(torch.cat([features, rescale(accel, self.accel_range).unsqueeze(-1)], dim=-1))


class VCritic(nn.Module):
    """V(o_i history, neighbours' o_j) [B] for PPO/A2C; a state value, so no actions."""

    def __init__(self, obs_dim: int, hidden: int):
        super().__init__()
        self.encoder = Encoder(obs_dim, hidden)
        self.pool = NeighbourPool(obs_dim, hidden)
        self.v = mlp(3 * hidden, hidden, 1)

    def forward(self, window, valid, nb_obs, nb_mask) -> torch.Tensor:
        return self.v(torch.cat([self.encoder(window, valid), self.pool(nb_obs, nb_mask)], dim=-1)).squeeze(-1)

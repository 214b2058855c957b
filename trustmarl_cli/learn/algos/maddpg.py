"""MADDPG (Lowe et al. 2017): deterministic actor with a centralized critic, parameters shared
across CAVs. The lateral action goes through a straight-through Gumbel-softmax (as in Lowe 2017's
discrete tasks); the longitudinal one is squash(μ) onto [lo, hi] with Gaussian exploration noise. Ours: twin
critics with the minimum in the target (clipped double-Q, Fujimoto 2018) instead of one critic.
"""

from __future__ import annotations

import torch
from torch import nn

from trustmarl_cli.learn.algos.base import Learner, sent_accel
from trustmarl_cli.learn.networks import QCritic, gumbel_softmax_hard, neutral_u, rescale, squash
from trustmarl_cli.learn.replay import Batch

ACTION_REGULARIZER = 1e-3  # weight of (μ - u_0)² in the actor loss (the MADDPG reference code's 1e-3 μ²) [-]


class MADDPG(Learner):
    algorithm = "maddpg"
    off_policy = True

    def build(self) -> None:
        cfg, dim = self.config, self.layout.dim
        self.critics = nn.ModuleList([QCritic(dim, cfg.hidden, cfg.accel_range) for _ in range(2)])
        self.target_critics = self.target_of(self.critics)
        self.target_actor = self.target_of(self.actor)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.lr)
        self.critic_opt = torch.optim.Adam(self.critics.parameters(), lr=cfg.lr)

    def modules(self):
        return {"actor": self.actor, "target_actor": self.target_actor, "critics": self.critics,
                "target_critics": self.target_critics}

    def optimizers(self):
        return {"actor": self.actor_opt, "critic": self.critic_opt}

    def explore(self, mean, log_std, generator):
        """u such that squash(u) = clip(squash(μ) + N(0, (σ_e half)²), lo, hi), half = (hi - lo)/2
        (σ_e a_max when the range is symmetric, ±a_max)."""
        accel_range = self.config.accel_range
        half = 0.5 * (accel_range[1] - accel_range[0])
        noisy = squash(mean, accel_range) + self.config.exploration_noise * half * torch.randn(
            mean.shape, generator=generator)
        return torch.atanh(rescale(noisy, accel_range).clamp(-1.0 + 1e-6, 1.0 - 1e-6))

    def update_on(self, b: Batch) -> dict[str, float]:
        cfg, accel_range, gen = self.config, self.config.accel_range, self.generator

        # 1. Target (Lowe Eq 6): y = r + γ(1 - d) min_i Q'_i(s', μ'(s')), μ' the target actor.
        with torch.no_grad():
            logits, mean, _ = self.target_actor(b.next_window, b.next_valid, b.next_mask)
            lateral_next = gumbel_softmax_hard(logits, cfg.gumbel_temperature, gen)
            q_next = self.target_q(b, sent_accel(squash(mean, accel_range), b.next_accel_lo, b.next_accel_hi, cfg))
            y = b.reward + cfg.gamma * (1.0 - b.done) * (q_next * lateral_next).sum(-1)

        # 2. Critics (Lowe Eq 6): regress Q_i(s, a) on y at the action taken.
        features, critic_loss, q_taken = self.fit_critics(b, y)

        # 3. Actor (Lowe Eq 5): ascend Q_1(s, μ(s)) through the Gumbel-softmax one-hot and tanh(μ).
        logits, mean, _ = self.actor(b.window, b.valid, b.mask)
        lateral = gumbel_softmax_hard(logits, cfg.gumbel_temperature, gen)
        # valued as the gate sends it, in the realisable range (base.sent_accel)
        q = self.critics[0].head(features[0].detach(), sent_accel(squash(mean, accel_range), b.accel_lo, b.accel_hi, cfg))
        # Regularized towards u_0, the u of 0 m/s^2 (u = 0 when the range is symmetric, as in the reference code).
        actor_loss = -(q * lateral).sum(-1).mean() + ACTION_REGULARIZER * ((mean - neutral_u(accel_range)) ** 2).mean()
        self.optimizer_step(self.actor_opt, actor_loss, self.actor.parameters())

        # 4. Targets follow by Polyak averaging.
        self.polyak(self.target_critics, self.critics)
        self.polyak(self.target_actor, self.actor)
        return {"critic_loss": float(critic_loss.detach()), "actor_loss": float(actor_loss.detach()),
                "q_mean": float(q_taken[0].mean().detach())}

"""MASAC: soft actor-critic (Haarnoja et al. 2018, with automatic temperature) for the hybrid
action, parameters shared across CAVs, centralized twin critics.

The critics value the acceleration as the gate sends it, mapped onto (or, for "clip" policies, bounded
into) the CAV's realisable range (`base.sent_accel`; replay stores that range), so the actor is never
credited for a proposal that would not run.

The lateral head is categorical and handled in expectation (discrete SAC, Christodoulou 2019);
the longitudinal head is a squashed Gaussian, reparameterized. The policy factorizes,
π(lat, long | h) = π_lat · π_long, and each head has its own temperature α and target entropy
(Delalleau et al. 2019 for the hybrid form).
"""

from __future__ import annotations

import math

import torch
from torch import nn

from trustmarl_cli.learn.algos.base import Learner, sent_accel
from trustmarl_cli.learn.networks import QCritic, categorical, finite_log_probs, sample_squashed
from trustmarl_cli.learn.replay import Batch


class MASAC(Learner):
    algorithm = "masac"
    off_policy = True

    def build(self) -> None:
        cfg, dim = self.config, self.layout.dim
        self.critics = nn.ModuleList([QCritic(dim, cfg.hidden, cfg.accel_range) for _ in range(2)])
        self.target_critics = self.target_of(self.critics)
        self.log_alpha = nn.Parameter(torch.full((2,), math.log(cfg.init_alpha)))  # [lateral, longitudinal]
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.lr)
        self.critic_opt = torch.optim.Adam(self.critics.parameters(), lr=cfg.lr)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=cfg.lr)

    def modules(self):
        return {"actor": self.actor, "critics": self.critics, "target_critics": self.target_critics,
                "alpha": nn.ParameterList([self.log_alpha])}

    def optimizers(self):
        return {"actor": self.actor_opt, "critic": self.critic_opt, "alpha": self.alpha_opt}

    def update_on(self, b: Batch) -> dict[str, float]:
        cfg, accel_range, gen = self.config, self.config.accel_range, self.generator
        alpha_lat, alpha_long = self.log_alpha.exp().detach()

        # 1. Soft target (Haarnoja Eq 3): y = r + γ(1 - d) V(s'), with the lateral head in expectation,
        #    V(s') = Σ_l π(l|s') [min_i Q'_i(s', l, ã') - α_lat log π(l|s')] - α_long log π(ã'|s').
        with torch.no_grad():
            logits, mean, log_std = self.actor(b.next_window, b.next_valid, b.next_mask)
            probs, log_probs = categorical(logits)
            a_next, _, logp_next = sample_squashed(mean, log_std, accel_range, gen)
            q_next = self.target_q(b, sent_accel(a_next, b.next_accel_lo, b.next_accel_hi, cfg))
            soft_q = probs * (q_next - alpha_lat * finite_log_probs(log_probs))
            y = b.reward + cfg.gamma * (1.0 - b.done) * (soft_q.sum(-1) - alpha_long * logp_next)

        # 2. Critics (Haarnoja Eq 5): both Q_i(s, l, a) regress on y at the action taken.
        features, critic_loss, q_taken = self.fit_critics(b, y)

        # 3. Actor (Haarnoja Eq 7), lateral in expectation, longitudinal reparameterized:
        #    E[Σ_l π(l) (α_lat log π(l) - min_i Q_i(s, l, ã)) + α_long log π(ã)].
        #    The critics' encodings of s are reused, detached, with the updated heads.
        logits, mean, log_std = self.actor(b.window, b.valid, b.mask)
        probs, log_probs = categorical(logits)
        a_new, _, logp_long = sample_squashed(mean, log_std, accel_range, gen)
        a_run = sent_accel(a_new, b.accel_lo, b.accel_hi, cfg)  # what the gate would send: Q only ever saw such actions
        q_new = torch.min(*[c.head(f.detach(), a_run) for c, f in zip(self.critics, features)])
        p_log_p = probs * finite_log_probs(log_probs)
        actor_loss = ((alpha_lat * p_log_p - probs * q_new).sum(-1) + alpha_long * logp_long).mean()
        self.optimizer_step(self.actor_opt, actor_loss, self.actor.parameters())

        # 4. Temperatures (Haarnoja 2018b Eq 18), one per head: J(α) = E[α (H - H̄)].
        entropy_lat = -p_log_p.sum(-1).detach()
        target_lat = cfg.lateral_entropy_ratio * torch.log(b.mask.sum(-1).float())
        entropy_long = -logp_long.detach()
        alpha_loss = (self.log_alpha[0] * (entropy_lat - target_lat)).mean() + (
            self.log_alpha[1] * (entropy_long - cfg.long_target_entropy)).mean()
        self.optimizer_step(self.alpha_opt, alpha_loss, [self.log_alpha])

        # 5. Target critics follow by Polyak averaging.
        self.polyak(self.target_critics, self.critics)
        return {"critic_loss": float(critic_loss.detach()), "actor_loss": float(actor_loss.detach()), "alpha_loss": float(alpha_loss.detach()),
                "alpha_lateral": float(alpha_lat), "alpha_long": float(alpha_long),
                "entropy_lateral": float(entropy_lat.mean()), "entropy_long": float(entropy_long.mean()),
                "q_mean": float(q_taken[0].mean().detach())}

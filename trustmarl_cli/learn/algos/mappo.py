"""MAPPO (Yu et al. 2022): clipped PPO with a centralized V critic and GAE, parameters shared
across CAVs, over the factorized policy Categorical(lateral) x tanh-squashed Normal(longitudinal).

The log-probability of the longitudinal action is taken on the stored pre-squash u, so the tanh
Jacobian cancels in the ratio; the entropy bonus is the categorical entropy plus the Gaussian
entropy of u.
"""

from __future__ import annotations

import torch

from trustmarl_cli.learn.algos.onpolicy import OnPolicyLearner
from trustmarl_cli.learn.replay import RolloutStore


class MAPPO(OnPolicyLearner):
    algorithm = "mappo"

    def update_on(self, store: RolloutStore) -> dict[str, float]:
        cfg = self.config
        rollout = self.prepare(store)
        if rollout is None:
            return {}
        stats = {"policy_loss": 0.0, "value_loss": 0.0, "entropy": 0.0, "clip_fraction": 0.0}
        n_steps = 0
        for _ in range(cfg.ppo_epochs):
            order = torch.randperm(len(rollout), generator=self.generator)
            for idx in order.chunk(cfg.ppo_minibatches):
                x, mb = self.take(rollout, idx)
                # Yu 2022 Eq 1 (PPO's clipped surrogate, Schulman 2017 Eq 7):
                #   L = -E[min(ρ A, clip(ρ, 1 - ε, 1 + ε) A)],  ρ = π(a|o) / π_old(a|o)
                logp, entropy = self.log_prob_entropy(x, mb.lateral, mb.raw_accel)
                ratio = torch.exp(logp - mb.old_logp)
                clipped = ratio.clamp(1.0 - cfg.ppo_clip, 1.0 + cfg.ppo_clip)
                policy_loss = -torch.min(ratio * mb.advantage, clipped * mb.advantage).mean()
                # Value loss: (V(s) - R)², R = A_GAE + V_old (Yu 2022 Eq 2, without value clipping).
                value_loss = ((self.value(x) - mb.returns) ** 2).mean()
                loss = policy_loss + cfg.value_coef * value_loss - cfg.entropy_coef * entropy.mean()
                self.optimizer_step(self.opt, loss, self.parameters())
                stats["policy_loss"] += float(policy_loss.detach())
                stats["value_loss"] += float(value_loss.detach())
                stats["entropy"] += float(entropy.mean().detach())
                stats["clip_fraction"] += float(((ratio - 1.0).abs() > cfg.ppo_clip).float().mean())
                n_steps += 1
        return {name: value / n_steps for name, value in stats.items()}

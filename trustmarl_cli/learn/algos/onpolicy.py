"""What MAPPO and MAA2C share: the V critic, one optimizer over actor and critic, and the
rollout preparation (values, GAE along each agent's chain, π_old); only the loss differs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from trustmarl_cli.learn.algos.base import Learner
from trustmarl_cli.learn.networks import VCritic, categorical, categorical_entropy, gaussian_entropy, squashed_log_prob
from trustmarl_cli.learn.replay import RolloutStore, gae

VALUE_CHUNK = 4096  # windows per no-grad value pass [-]


@dataclass(frozen=True)
class Rollout:
    inputs: dict[str, torch.Tensor]  # window, valid, mask, nb_obs, nb_mask, ... of the trainable rows
    lateral: torch.Tensor
    raw_accel: torch.Tensor
    advantage: torch.Tensor  # normalized
    returns: torch.Tensor  # A + V (value targets)
    old_logp: torch.Tensor  # log π_old(a | window) of the actions taken

    def __len__(self) -> int:
        return self.lateral.shape[0]


class OnPolicyLearner(Learner):
    off_policy = False
    gae_lambda: float | None = None  # None: the config's

    def build(self) -> None:
        self.critic = VCritic(self.layout.dim, self.config.hidden)
        self.opt = torch.optim.Adam([*self.actor.parameters(), *self.critic.parameters()], lr=self.config.lr)

    def modules(self):
        return {"actor": self.actor, "critic": self.critic}

    def optimizers(self):
        return {"actor_critic": self.opt}

    def parameters(self):
        return [*self.actor.parameters(), *self.critic.parameters()]

    def value(self, x: dict[str, torch.Tensor]) -> torch.Tensor:
        return self.critic(x["window"], x["valid"], x["nb_obs"], x["nb_mask"])

    def log_prob_entropy(self, x: dict[str, torch.Tensor], lateral: torch.Tensor, raw_accel: torch.Tensor):
        """(log π(lat, long | window) [B], entropy of both heads [B]); the policy factorizes."""
        logits, mean, log_std = self.actor(x["window"], x["valid"], x["mask"])
        probs, log_probs = categorical(logits)
        logp = log_probs.gather(1, lateral.unsqueeze(1)).squeeze(1) + squashed_log_prob(
            mean, log_std, raw_accel, self.config.accel_range)
        return logp, categorical_entropy(probs, log_probs) + gaussian_entropy(log_std)

    @torch.no_grad()
    def prepare(self, store: RolloutStore) -> Rollout | None:
        """Values of every rollout row, GAE, and π_old recomputed on the same windows as training
        (act() encodes the same k-decision windows; recomputing makes the first ratio 1 to the last bit)."""
        k = self.config.history_k
        counters = store.rollout()
        if counters.size == 0:
            return None
        values = np.concatenate([self.value(store.inputs(chunk, k)).numpy()
                                 for chunk in np.array_split(counters, max(1, -(-counters.size // VALUE_CHUNK)))])
        lam = self.config.gae_lambda if self.gae_lambda is None else self.gae_lambda
        advantage, trainable = gae(store, counters, values, self.config.gamma, lam)
        if not trainable.any():
            return None
        rows = counters[trainable]
        x = store.inputs(rows, k)
        idx = rows % store.capacity
        lateral = torch.from_numpy(store.lateral[idx].astype(np.int64))
        raw_accel = torch.from_numpy(store.raw_accel[idx])
        adv = torch.from_numpy(advantage[trainable])
        returns = adv + torch.from_numpy(values[trainable])
        old_logp, _ = self.log_prob_entropy(x, lateral, raw_accel)
        adv = (adv - adv.mean()) / (adv.std(unbiased=False) + 1e-8)
        return Rollout(x, lateral, raw_accel, adv, returns, old_logp)

    @staticmethod
    def take(r: Rollout, idx: torch.Tensor) -> tuple[dict[str, torch.Tensor], Rollout]:
        x = {name: value[idx] for name, value in r.inputs.items()}
        return x, Rollout(x, r.lateral[idx], r.raw_accel[idx], r.advantage[idx], r.returns[idx], r.old_logp[idx])


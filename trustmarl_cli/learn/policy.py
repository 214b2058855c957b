"""Batched inference for the learned controllers: one LSTMCell step per decision for every CAV,
with each CAV's hidden state carried by its vehicle slot, deterministic actions."""

from __future__ import annotations

import numpy as np
import torch

from trustmarl_cli.learn.checkpoint import load_checkpoint
from trustmarl_cli.learn.config import ObservationLayout
from trustmarl_cli.learn.networks import Actor


class PolicyRunner:
    """Deterministic policy of a checkpoint, batched over vehicle slots.

    `reset(n_slots)` once per episode; `act(slots, obs, mask)` at every decision step with every
    CAV present. A slot first seen starts from a zero state; a slot missing from a call (its
    vehicle left) is forgotten (zeroed), so a slot is never fed a stale state.
    """

    def __init__(self, actor: Actor, a_max_mps2: float, layout: ObservationLayout, threads: int = 1):
        torch.set_num_threads(threads)  # process-wide; set once here
        self.actor = actor.eval()
        self.a_max = float(a_max_mps2)
        self.layout = layout
        self.hidden_size = actor.encoder.hidden
        self.reset(0)

    @staticmethod
    def from_checkpoint(path, expect_method: str | None = None, expect_layout: ObservationLayout | None = None,
                        threads: int = 1) -> PolicyRunner:
        """CheckpointError (one line) for a missing, corrupted or mismatching file."""
        ckpt = load_checkpoint(path, expect_method=expect_method, expect_layout=expect_layout)
        actor = Actor(ckpt.spec.layout.dim, ckpt.spec.config.hidden)
        actor.load_state_dict(ckpt.state["actor"])
        return PolicyRunner(actor, ckpt.spec.config.a_max_mps2, ckpt.spec.layout, threads)

    def reset(self, n_slots: int) -> None:
        self.h = torch.zeros(n_slots, self.hidden_size)
        self.c = torch.zeros(n_slots, self.hidden_size)
        self._present = np.empty(0, dtype=np.int64)

    def _ensure(self, n_slots: int) -> None:
        if n_slots > self.h.shape[0]:
            grow = max(n_slots, 2 * self.h.shape[0]) - self.h.shape[0]
            self.h = torch.cat([self.h, torch.zeros(grow, self.hidden_size)])
            self.c = torch.cat([self.c, torch.zeros(grow, self.hidden_size)])

    def forget(self, slots) -> None:
        idx = torch.as_tensor(np.asarray(slots, dtype=np.int64))
        self.h[idx] = 0.0
        self.c[idx] = 0.0

    def act(self, slots, obs: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lateral_idx int64 [n], accel float32 [n] in [-a_max, a_max] m/s^2) for the CAVs in `slots`."""
        slots = np.asarray(slots, dtype=np.int64)
        if slots.size:
            self._ensure(int(slots.max()) + 1)
        departed = np.setdiff1d(self._present, slots, assume_unique=True)
        if departed.size:
            self.forget(departed)
        self._present = slots
        idx = torch.from_numpy(slots)
        with torch.inference_mode():
            h, c = self.actor.encoder.step(torch.from_numpy(np.asarray(obs, dtype=np.float32)),
                                           (self.h[idx], self.c[idx]))
            self.h[idx], self.c[idx] = h, c
            logits, mean, _ = self.actor.heads(h, torch.from_numpy(np.asarray(mask, dtype=bool)))
            return logits.argmax(-1).numpy(), (self.a_max * torch.tanh(mean)).numpy()

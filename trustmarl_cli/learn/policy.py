"""Batched inference for the learned controllers: one LSTM cell step per decision for every CAV,
with each CAV's hidden state carried by its vehicle slot, deterministic actions.

The checkpoint is read with torch; the forward pass then runs in numpy on the actor's float32
weights. At one decision per 0.1 s this is the hot loop of a learned episode, and for 10-40
agents torch's per-call dispatch costs several times the arithmetic (bench/train.py prints both).
`tests/test_learn_checkpoint.py` checks that it matches the torch actor step for step.
"""

from __future__ import annotations

import numpy as np

from trustmarl_cli.learn.checkpoint import load_checkpoint
from trustmarl_cli.learn.config import N_LATERAL, ObservationLayout


def _sigmoid(x: np.ndarray) -> np.ndarray:
    """σ(x) written with tanh, which cannot overflow for large |x|."""
    return 0.5 * (1.0 + np.tanh(0.5 * x))


class PolicyRunner:
    """Deterministic policy of a checkpoint, batched over vehicle slots.

    `reset(n_slots)` once per episode; `act(slots, obs, mask)` at every decision step with every
    CAV present. A slot first seen starts from a zero state; a slot missing from a call (its
    vehicle left) is forgotten (zeroed), so a slot is never fed a stale state.
    """

    def __init__(self, actor, a_max_mps2: float, layout: ObservationLayout, threads: int = 1):
        import torch  # lazily: only the weights come from torch
        from threadpoolctl import threadpool_limits

        # Process-wide, set once here. Small matrices: a second BLAS thread only adds wake-ups
        # (measured in an episode: 430 µs per decision with two threads, 170 µs with one).
        torch.set_num_threads(threads)
        threadpool_limits(limits=threads, user_api="blas")
        weights = {name: value.detach().to(torch.float32).numpy().copy()
                   for name, value in actor.state_dict().items()}
        cell = "encoder.cell."
        # nn.LSTMCell's gate order is (input, forget, cell, output), stacked along the rows.
        self._w_input = np.ascontiguousarray(weights[cell + "weight_ih"].T)  # [D, 4H]
        self._w_hidden = np.ascontiguousarray(weights[cell + "weight_hh"].T)  # [H, 4H]
        self._bias = weights[cell + "bias_ih"] + weights[cell + "bias_hh"]  # [4H]
        linear = sorted({name.rsplit(".", 1)[0] for name in weights if name.startswith("head.")},
                        key=lambda name: int(name.split(".")[1]))
        self._head = [(np.ascontiguousarray(weights[f"{name}.weight"].T), weights[f"{name}.bias"]) for name in linear]
        self.a_max = np.float32(a_max_mps2)
        self.layout = layout
        self.hidden_size = actor.encoder.hidden
        self.reset(0)

    @staticmethod
    def from_checkpoint(path, expect_method: str | None = None, expect_layout: ObservationLayout | None = None,
                        threads: int = 1) -> PolicyRunner:
        """CheckpointError (one line) for a missing, corrupted or mismatching file."""
        from trustmarl_cli.learn.networks import Actor

        ckpt = load_checkpoint(path, expect_method=expect_method, expect_layout=expect_layout)
        actor = Actor(ckpt.spec.layout.dim, ckpt.spec.config.hidden)
        actor.load_state_dict(ckpt.state["actor"])
        return PolicyRunner(actor, ckpt.spec.config.a_max_mps2, ckpt.spec.layout, threads)

    def reset(self, n_slots: int) -> None:
        self.h = np.zeros((n_slots, self.hidden_size), dtype=np.float32)
        self.c = np.zeros((n_slots, self.hidden_size), dtype=np.float32)
        self._present = np.zeros(n_slots, dtype=bool)

    def _ensure(self, n_slots: int) -> None:
        have = self.h.shape[0]
        if n_slots > have:
            grow = max(n_slots, 2 * have) - have
            self.h = np.concatenate([self.h, np.zeros((grow, self.hidden_size), dtype=np.float32)])
            self.c = np.concatenate([self.c, np.zeros((grow, self.hidden_size), dtype=np.float32)])
            self._present = np.concatenate([self._present, np.zeros(grow, dtype=bool)])

    def forget(self, slots) -> None:
        slots = np.asarray(slots, dtype=np.int64)
        self.h[slots] = 0.0
        self.c[slots] = 0.0
        self._present[slots] = False

    def act(self, slots, obs: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lateral_idx int64 [n], accel float32 [n] in [-a_max, a_max] m/s^2) for the CAVs in `slots`."""
        slots = np.asarray(slots, dtype=np.int64)
        if slots.size:
            self._ensure(int(slots.max()) + 1)
        now = np.zeros(self._present.size, dtype=bool)
        now[slots] = True
        departed = self._present & ~now
        if departed.any():
            self.forget(np.flatnonzero(departed))
        self._present = now
        h, c = self._cell(np.asarray(obs, dtype=np.float32), self.h[slots], self.c[slots])
        self.h[slots], self.c[slots] = h, c
        out = h
        for k, (weight, bias) in enumerate(self._head):
            out = out @ weight + bias
            if k < len(self._head) - 1:
                np.maximum(out, 0.0, out=out)
        logits = np.where(np.asarray(mask, dtype=bool), out[:, :N_LATERAL], -np.inf)
        return logits.argmax(-1).astype(np.int64), self.a_max * np.tanh(out[:, N_LATERAL])

    def _cell(self, obs: np.ndarray, h: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One nn.LSTMCell step (Eq 15) for every agent: (h, c) -> (h', c')."""
        n_hidden = self.hidden_size
        gates = obs @ self._w_input + h @ self._w_hidden + self._bias
        sig = _sigmoid(gates)
        cell_input = np.tanh(gates[:, 2 * n_hidden:3 * n_hidden])
        c_new = sig[:, n_hidden:2 * n_hidden] * c + sig[:, :n_hidden] * cell_input
        h_new = sig[:, 3 * n_hidden:] * np.tanh(c_new)
        return h_new, c_new

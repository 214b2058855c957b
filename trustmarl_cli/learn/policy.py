"""Batched inference for the learned controllers: each CAV acts on its k-decision sliding window
(Eqs 15-16), encoded from a zero LSTM state at every decision as in training, deterministic actions.

The checkpoint is read with torch; the forward pass then runs in numpy on the actor's float32
weights: for 10-40 agents torch's per-call dispatch costs several times the arithmetic
(bench/train.py prints both). Each agent's window is kept per vehicle slot (`learn.window`), as
the input projection W_ih o + b of each observation (computed once, when it arrives); a decision
then costs one batched cell pass over [n_agents, k] with the recurrent matrix. A vehicle with
fewer than k decisions is left-padded and its padded steps leave the state at zero, exactly as
the replay pads its windows. `tests/test_sliding_window.py` checks it against the learner's forward
on replay windows, `tests/test_learn_checkpoint.py` against `Learner.act`.

Its matrix products run on numpy's BLAS (`arithmetic="blas"`), whose CPU-chosen kernel moves their last bits
from one machine to another, or in one fixed summation order (`"fixed-order"`, `learn.fixed_order_loop`): the
same bits on every machine (`scenario.policy_arithmetic`, docs/decisions/scaleout.md, 'Determinism').
"""

from __future__ import annotations

import numpy as np

from trustmarl_cli.learn.checkpoint import load_checkpoint
from trustmarl_cli.learn.config import N_LATERAL, LearnerConfig, ObservationLayout
from trustmarl_cli.learn.window import ObservationWindows
from trustmarl_cli.spec.models import POLICY_ARITHMETIC


def _blas_product(a: np.ndarray, w: np.ndarray) -> np.ndarray:
    return a @ w


class PolicyRunner:
    """Deterministic policy of a checkpoint, batched over vehicle slots.

    `reset(n_slots)` once per episode; `act(slots, obs, mask)` at every decision step with every
    CAV present. A slot first seen starts a window of one decision; a slot missing from a call (its
    vehicle left) is forgotten, so a slot is never fed a stale history. `history_k` is the k the
    checkpoint was trained with (`LearnerConfig.history_k`); `arithmetic` one of `POLICY_ARITHMETIC`.
    """

    def __init__(self, actor, accel_range: tuple[float, float], layout: ObservationLayout, threads: int = 1,
                 history_k: int = LearnerConfig.history_k, accel_mapping: str = LearnerConfig.accel_mapping,
                 arithmetic: str = "blas"):
        import torch  # lazily: only the weights come from torch
        from threadpoolctl import threadpool_limits

        # Process-wide, set once here. Small matrices: a second BLAS thread only adds wake-ups
        # (measured in an episode: 430 µs per decision with two threads, 170 µs with one).
        torch.set_num_threads(threads)
        threadpool_limits(limits=threads, user_api="blas")
        if arithmetic == "fixed-order":
            from trustmarl_cli.learn.fixed_order_loop import product  # numba, lazily

            self._product = product
        elif arithmetic == "blas":
            self._product = _blas_product
        else:
            raise ValueError(f"arithmetic {arithmetic!r}: one of {', '.join(POLICY_ARITHMETIC)}")
        weights = {name: value.detach().to(torch.float32).numpy().copy()
                   for name, value in actor.state_dict().items()}
        cell = "encoder.cell."
        # nn.LSTMCell's gate order is (input, forget, cell, output), stacked along the rows. Here the columns
        # are reordered to (input, forget, output, cell) and the three sigmoid gates' scaled by 1/2 (exact in
        # floating point), so that one tanh over all 4H pre-activations gives σ(z) = (1 + tanh(z/2))/2 and
        # the cell input tanh(z) alike (`_cell`).
        n_hidden = actor.encoder.hidden
        order = np.r_[0:2 * n_hidden, 3 * n_hidden:4 * n_hidden, 2 * n_hidden:3 * n_hidden]
        scale = np.r_[np.full(3 * n_hidden, 0.5), np.ones(n_hidden)].astype(np.float32)
        self._w_input = np.ascontiguousarray(weights[cell + "weight_ih"].T[:, order] * scale)  # [D, 4H]
        self._w_hidden = np.ascontiguousarray(weights[cell + "weight_hh"].T[:, order] * scale)  # [H, 4H]
        self._bias = (weights[cell + "bias_ih"] + weights[cell + "bias_hh"])[order] * scale  # [4H]
        linear = sorted({name.rsplit(".", 1)[0] for name in weights if name.startswith("head.")},
                        key=lambda name: int(name.split(".")[1]))
        self._head = [(np.ascontiguousarray(weights[f"{name}.weight"].T), weights[f"{name}.bias"]) for name in linear]
        lo, hi = accel_range  # a = mid + half tanh(u) (networks.squash), in float32 as the weights
        self._accel_mid, self._accel_half = np.float32(0.5 * (hi + lo)), np.float32(0.5 * (hi - lo))
        self.accel_range = (float(lo), float(hi))
        self.accel_mapping = accel_mapping  # how the gate turns the action into what is sent (learn/action.py)
        self.layout = layout
        self.hidden_size = actor.encoder.hidden
        self.history_k = int(history_k)
        self._windows = ObservationWindows(self.history_k, 4 * self.hidden_size)  # projected inputs
        self.reset(0)

    @staticmethod
    def from_checkpoint(path, expect_method: str | None = None, expect_layout: ObservationLayout | None = None,
                        threads: int = 1, arithmetic: str = "blas") -> PolicyRunner:
        """CheckpointError (one line) for a missing, corrupted or mismatching file."""
        from trustmarl_cli.learn.networks import Actor

        ckpt = load_checkpoint(path, expect_method=expect_method, expect_layout=expect_layout)
        actor = Actor(ckpt.spec.layout.dim, ckpt.spec.config.hidden)
        actor.load_state_dict(ckpt.state["actor"])
        return PolicyRunner(actor, ckpt.spec.config.accel_range, ckpt.spec.layout, threads,
                            history_k=ckpt.spec.config.history_k, accel_mapping=ckpt.spec.config.accel_mapping,
                            arithmetic=arithmetic)

    def reset(self, n_slots: int = 0) -> None:
        """A new episode: every window forgotten (`n_slots` is a sizing hint, unused)."""
        self._windows.reset()

    def forget(self, slots) -> None:
        """End the windows of `slots`: their next decision starts a fresh one."""
        self._windows.forget(slots)

    def act(self, slots, obs: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lateral_idx int64 [n], accel float32 [n] in the config's [lo, hi] m/s^2) for the CAVs in `slots`,
        each on its window of its last k observations, `obs` [n, D] the newest."""
        slots = np.asarray(slots, dtype=np.int64)
        projected = self._product(np.asarray(obs, dtype=np.float32), self._w_input) + self._bias
        window, valid = self._windows.push(slots, projected)
        out = self._encode(window, valid)
        for k, (weight, bias) in enumerate(self._head):
            out = self._product(out, weight) + bias
            if k < len(self._head) - 1:
                np.maximum(out, 0.0, out=out)
        logits = np.where(np.asarray(mask, dtype=bool), out[:, :N_LATERAL], -np.inf)
        accel = self._accel_mid + self._accel_half * np.tanh(out[:, N_LATERAL])
        return logits.argmax(-1).astype(np.int64), accel

    def _encode(self, projected: np.ndarray, valid: np.ndarray) -> np.ndarray:
        """h after the nn.LSTMCell (Eq 15) ran from a zero state over each agent's window [n, k, 4H] of
        projected inputs: h [n, H]. Padded steps need no mask here: they lead the window, so h = c = 0 there,
        and their projected input is all zeros (`ObservationWindows` pads with zeros), so the cell input
        tanh(0) = 0 keeps c' = f·0 + i·0 = 0 and h' = o·tanh(0) = 0, exactly as skipping them would."""
        n, k = valid.shape
        h = np.zeros((n, self.hidden_size), dtype=np.float32)
        c = np.zeros_like(h)
        real = valid.any(0)
        for t in range(int(real.argmax()) if real.any() else k, k):
            h, c = self._cell(projected[:, t], h, c)
        return h

    def _cell(self, projected: np.ndarray, h: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One nn.LSTMCell step for every agent, its input projection given (gate columns as in __init__):
        (h, c) -> (h', c'), in few numpy calls (their dispatch, not the arithmetic, is the cost here)."""
        n_hidden = self.hidden_size
        z = self._product(h, self._w_hidden)
        z += projected
        np.tanh(z, out=z)
        sig = z[:, :3 * n_hidden]
        sig += 1.0  # 2σ of the input, forget and output gates
        c_new = sig[:, n_hidden:2 * n_hidden] * c
        c_new += sig[:, :n_hidden] * z[:, 3 * n_hidden:]
        c_new *= 0.5
        h_new = np.tanh(c_new)
        h_new *= sig[:, 2 * n_hidden:]
        h_new *= 0.5
        return h_new, c_new

"""Acting and training see the same k-decision window (Eqs 15-16): the trainer's `Learner.act`, the
controllers' numpy `PolicyRunner.act` and the learner's forward on the replay's window of the same
transition give the same deterministic action, for agents with short histories, full sliding
windows, an agent that leaves and comes back, and one whose transition was terminal."""

from __future__ import annotations

import numpy as np
import torch
from learn_toy import TOY_CONFIG, TOY_LAYOUT

from trustmarl_cli.learn.algos import build_learner
from trustmarl_cli.learn.checkpoint import save_checkpoint
from trustmarl_cli.learn.networks import squash
from trustmarl_cli.learn.policy import PolicyRunner
from trustmarl_cli.learn.replay import AgentSteps
from trustmarl_cli.learn.window import ObservationWindows

K = TOY_CONFIG.history_k  # 4
# Agents present at each decision: 0 stays throughout (its window fills and slides), 1 arrives late
# (short histories), 2 leaves after decision 3 and comes back at 6 (a new chain), 3 has a terminal
# transition at decision 4 but stays in the network (the trainer ends its window there).
PRESENT = [[0, 2], [0, 2], [0, 1, 2], [0, 1, 2, 3], [0, 1, 3], [0, 1, 3], [0, 1, 2, 3], [3, 0, 2, 1],
           [1, 3, 0], [0, 1, 2, 3]]
TERMINAL_WHILE_PRESENT = {(4, 3)}  # (decision, slot)


def test_acting_and_the_replay_window_give_the_same_action(tmp_path):
    torch.manual_seed(0)
    learner = build_learner("masac", TOY_LAYOUT, TOY_CONFIG, seed=1)
    path = tmp_path / "p.pt"
    save_checkpoint(path, learner, method="marl")
    runner = PolicyRunner.from_checkpoint(path, expect_layout=TOY_LAYOUT)
    runner.reset()
    windows = ObservationWindows(K, TOY_LAYOUT.dim)
    rng = np.random.default_rng(0)
    acted, counters = [], []
    for t, slots in enumerate(PRESENT):
        slots = np.array(slots)
        obs = rng.normal(size=(slots.size, TOY_LAYOUT.dim)).astype(np.float32)
        mask = np.ones((slots.size, 3), bool)
        mask[:, 2] = rng.random(slots.size) < 0.5
        window, valid = windows.push(slots, obs)
        lateral, accel, _ = learner.act(window, mask, valid, deterministic=True)
        run_lateral, run_accel = runner.act(slots, obs, mask)
        assert np.array_equal(lateral, run_lateral) and np.allclose(accel, run_accel, atol=1e-5)
        # Stored as the trainer stores it: done where the agent is gone at the next decision or its step ended it.
        after = set(PRESENT[t + 1]) if t + 1 < len(PRESENT) else set(slots.tolist())
        done = np.array([s not in after or (t, s) in TERMINAL_WHILE_PRESENT for s in slots.tolist()])
        counters.append(learner.buffer.add(AgentSteps(
            keys=slots.tolist(), obs=obs, mask=mask, lateral=lateral, accel=accel, raw_accel=np.zeros(slots.size),
            reward=np.zeros(slots.size), done=done, neighbours=np.full((slots.size, 1), -1))))
        windows.forget(slots[done])
        runner.forget(slots[done])
        acted.append((window.copy(), valid.copy(), lateral, accel))

    lengths = [valid.sum(1).tolist() for _, valid, _, _ in acted]
    assert lengths[2] == [3, 1, 3] and lengths[6] == [4, 4, 1, 2] and lengths[9][0] == K  # short, slid, restarted
    for (window, valid, lateral, accel), rows in zip(acted, counters):
        batch = learner.buffer.batch(rows, K)
        assert torch.equal(batch.window, torch.from_numpy(window)) and torch.equal(batch.valid, torch.from_numpy(valid))
        with torch.no_grad():
            logits, mean, _ = learner.actor(batch.window, batch.valid, batch.mask)
        assert np.array_equal(logits.argmax(-1).numpy(), lateral)
        np.testing.assert_allclose(squash(mean, TOY_CONFIG.accel_range).numpy(), accel, atol=1e-5)


def test_windows_are_left_padded_with_zeros_and_forget_absent_agents():
    windows = ObservationWindows(3, 2)
    windows.push([5], [[1.0, 1.0]])
    window, valid = windows.push([5, 9], [[2.0, 2.0], [7.0, 7.0]])
    assert valid.tolist() == [[False, True, True], [False, False, True]]
    assert window[:, :, 0].tolist() == [[0.0, 1.0, 2.0], [0.0, 0.0, 7.0]]
    window, valid = windows.push([5], [[3.0, 3.0]])
    window, valid = windows.push([5, 9], [[4.0, 4.0], [8.0, 8.0]])  # 9 was absent: a fresh window
    assert window[:, :, 0].tolist() == [[2.0, 3.0, 4.0], [0.0, 0.0, 8.0]] and valid[1].sum() == 1

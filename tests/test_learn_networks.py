"""The encoder's two uses agree, short histories pad correctly, inference is deterministic."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from learn_toy import TOY_CONFIG, TOY_LAYOUT

from trustmarl_cli.learn.algos import build_learner
from trustmarl_cli.learn.networks import Encoder
from trustmarl_cli.learn.replay import AgentSteps, ReplayBuffer


def test_window_with_a_short_history_equals_the_recurrent_steps():
    torch.manual_seed(0)
    enc = Encoder(5, 8)
    seq = torch.randn(3, 5)  # a vehicle that has made 3 decisions
    state = enc.zero_state(1)
    for t in range(3):
        state = enc.step(seq[t : t + 1], state)
    window = torch.cat([torch.randn(2, 5), seq]).unsqueeze(0)  # k = 5, two padded rows (garbage)
    valid = torch.tensor([[False, False, True, True, True]])
    assert torch.allclose(enc(window, valid), state[0], atol=1e-6)
    # and the padding is not ignored by accident: dropping the mask changes the encoding
    assert not torch.allclose(enc(window, torch.ones_like(valid)), state[0], atol=1e-4)


def _steps(keys, value, done=None, nb=None):
    n = len(keys)
    return AgentSteps(keys=keys, obs=np.full((n, 2), value, np.float32), mask=np.ones((n, 3), bool),
                      lateral=np.zeros(n, int), accel=np.full(n, value, np.float32),
                      raw_accel=np.zeros(n, np.float32), reward=np.full(n, value, np.float32),
                      done=np.zeros(n, bool) if done is None else np.asarray(done),
                      neighbours=np.full((n, 2), -1) if nb is None else np.asarray(nb))


def test_replay_walks_back_along_one_agent_and_pads_short_histories():
    buf = ReplayBuffer(100, obs_dim=2, max_neighbours=2)
    buf.add(_steps(["a"], 1.0))
    buf.add(_steps(["a", "b"], 2.0, nb=[[1, -1], [0, -1]]))
    buf.add(_steps(["b", "a"], 3.0, done=[True, False]))
    b = buf.batch(np.array([1]), k=3)  # agent a at step 2
    assert b.valid.tolist() == [[False, True, True]]
    assert b.window[0, :, 0].tolist() == [0.0, 1.0, 2.0]
    assert b.next_window[0, :, 0].tolist() == [1.0, 2.0, 3.0]
    assert b.nb_mask.tolist() == [[True, False]] and b.nb_accel[0, 0] == 2.0  # b's action at step 2
    # a's step 3 has no successor: not trainable; b's step 3 is terminal: trainable
    assert buf.trainable().tolist() == [0, 1, 2, 3]
    assert buf.nbytes_per_transition == 4 * 2 + 3 + 1 + 12 + 1 + 16 + 16 + 8  # ... + realisable [lo, hi]


def test_replay_hands_back_each_rows_realisable_range_and_its_successors():
    from dataclasses import replace

    from trustmarl_cli.learn.algos.base import realisable

    buf = ReplayBuffer(100, obs_dim=2, max_neighbours=2)
    buf.add(_steps(["a"], 1.0))  # no range stored: unbounded
    buf.add(replace(_steps(["a"], 2.0), accel_lo=np.array([-3.0]), accel_hi=np.array([0.25])))
    buf.add(replace(_steps(["a"], 3.0, done=[True]), accel_lo=np.array([-2.0]), accel_hi=np.array([0.5])))
    b = buf.batch(np.array([0, 1]), k=2)
    assert b.accel_lo.tolist() == [-np.inf, -3.0] and b.accel_hi.tolist() == [np.inf, 0.25]
    assert b.next_accel_lo.tolist() == [-3.0, -2.0] and b.next_accel_hi.tolist() == [0.25, 0.5]
    # the critics see the bounded action; the gradient passes straight through, beyond the bound too
    accel = torch.tensor([0.9, 0.9], requires_grad=True)
    bounded = realisable(accel, b.accel_lo, b.accel_hi)
    assert bounded.tolist() == pytest.approx([0.9, 0.25])
    (bounded * torch.tensor([2.0, -3.0])).sum().backward()  # a critic whose slope at the bound is -3
    assert accel.grad.tolist() == [2.0, -3.0]
    # a training state written before the range was stored loads as unbounded
    state = buf.state_dict()
    del state["accel_lo"], state["accel_hi"]
    fresh = ReplayBuffer(100, obs_dim=2, max_neighbours=2)
    fresh.load_state_dict(state)
    assert np.isinf(fresh.accel_lo[:3]).all() and np.isinf(fresh.accel_hi[:3]).all()


def test_replay_keys_do_not_link_across_episodes():
    buf = ReplayBuffer(100, obs_dim=2, max_neighbours=2)
    buf.add(_steps([7], 1.0))
    buf.new_episode()
    buf.add(_steps([7], 2.0))
    assert buf.prev[1] == -1 and buf.trainable().size == 0


def test_inference_is_deterministic_under_a_seed():
    obs = np.random.default_rng(0).normal(size=(6, TOY_LAYOUT.dim)).astype(np.float32)
    mask = np.ones((6, 3), bool)
    mask[:, 2] = False
    outs = []
    for _ in range(2):
        learner = build_learner("masac", TOY_LAYOUT, TOY_CONFIG, seed=3)
        outs.append(learner.act(obs, mask, generator=torch.Generator().manual_seed(5)))
    assert np.array_equal(outs[0][0], outs[1][0]) and np.array_equal(outs[0][1], outs[1][1])
    assert (outs[0][0] != 2).all()  # the masked action is never drawn
    lo, hi = TOY_CONFIG.accel_range
    assert np.all((outs[0][1] >= lo) & (outs[0][1] <= hi))

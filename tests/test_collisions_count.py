"""Braking that SUMO allows and collisions that count (issue 16, items 5 and 6), on the tiny network.

- Every vehicle runs under speedMode 27: a commanded -4 m/s^2 runs unclipped (31 clamps it at decel, 1.5).
- The learned action range is [-b_safe, a] = [-4, 1] m/s^2, tanh mapped affinely onto it, exactly at the ends;
  a checkpoint of the old symmetric config (`a_max_mps2`) loads and acts as it was trained.
- A CAV in a collision leaves the training episode: done, with the crash reward (trust/rewards.py).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from learn_toy import TOY_CONFIG, TOY_LAYOUT
from test_episode import _job

from trustmarl_cli.episode.loop import OpenEpisode
from trustmarl_cli.learn.algos import build_learner
from trustmarl_cli.learn.checkpoint import load_checkpoint, save_checkpoint
from trustmarl_cli.learn.config import N_LATERAL, LearnerConfig
from trustmarl_cli.learn.networks import neutral_u, squash
from trustmarl_cli.learn.policy import PolicyRunner
from trustmarl_cli.sim.session import SAFE_SPEED_MODE
from trustmarl_cli.train.curriculum import _safety_stats
from trustmarl_cli.train.env import ArrayEnv, Decision, outcomes
from trustmarl_cli.trust.params import TrustParams
from trustmarl_cli.trust.rewards import crash_reward


def _env_job(penetration=100.0):
    return _job(method="trust-marl", penetration=penetration, density=1200, warmup_s=30, duration_s=40,
                max_drain_s=0, policy_decision_interval_s=0.5)


# ----------------------------------------------------------------------------------------- item 5: braking
def _free_vehicle(session, ids):
    """A vehicle at speed with no leader within 80 m: braking 0.5 s at 4 m/s^2 leaves its safe speed above."""
    for veh_id in ids:
        lead = session.leader(veh_id, 80.0)
        if (lead is None or lead[1] > 80.0) and session.speeds([veh_id])[0] > 10.0:
            return veh_id
    return None


def test_speed_mode_27_lets_a_command_brake_at_b_safe_where_31_clamps_it_at_decel():
    assert SAFE_SPEED_MODE == 27
    with OpenEpisode(_job(method="human", penetration=70.0, density=600, warmup_s=30, duration_s=40,
                          max_drain_s=0)) as episode:
        stepper, session = episode.stepper, episode.session
        while stepper.time_s < 40.0 and stepper.advance():
            stepper.observe()
            stepper.apply(None)
        ids = list(episode.fleet.active_ids)
        assert {session._sumo.vehicle.getSpeedMode(v) for v in ids} == {27}  # every vehicle, humans too
        first = _free_vehicle(session, ids)
        second = _free_vehicle(session, [v for v in ids if v != first])
        assert first is not None and second is not None
        session._sumo.vehicle.setSpeedMode(second, 31)  # the mode of 0.3.x, for comparison
        before = session.speeds([first, second])
        session.set_accelerations([first, second], np.array([-4.0, -4.0]), 0.5)
        for _ in range(5):
            session.step()
        realised = (session.speeds([first, second]) - before) / 0.5
    assert realised[0] == pytest.approx(-4.0, abs=0.01)  # as commanded: the vType's decel is 1.5
    assert realised[1] == pytest.approx(-1.5, abs=0.01)  # speedMode 31: clamped at decel


# ------------------------------------------------------------------------------------ item 5: action range
def test_tanh_maps_onto_minus_four_to_one_exactly_at_the_ends():
    config = LearnerConfig()
    assert config.accel_range == (-4.0, 1.0)
    ends = squash(torch.tensor([-np.inf, -1e9, 1e9, np.inf]), config.accel_range)
    assert ends.tolist() == [-4.0, -4.0, 1.0, 1.0]
    assert squash(np.array([-np.inf, np.inf]), config.accel_range).tolist() == [-4.0, 1.0]
    assert float(squash(torch.tensor(0.0), config.accel_range)) == pytest.approx(-1.5)  # lo + (hi - lo)/2
    assert float(squash(torch.tensor(neutral_u(config.accel_range)), config.accel_range)) == pytest.approx(0.0)


@pytest.mark.parametrize("algo", ["masac", "maddpg", "mappo"])
def test_learner_and_policy_runner_reach_both_ends_exactly(tmp_path, algo):
    learner = build_learner(algo, TOY_LAYOUT, TOY_CONFIG, seed=0)
    obs = np.random.default_rng(0).normal(size=(4, TOY_LAYOUT.dim)).astype(np.float32)
    mask = np.ones((4, 3), dtype=bool)
    for bias, end in ((-1e6, -4.0), (1e6, 1.0)):
        with torch.no_grad():
            learner.actor.head[-1].bias[N_LATERAL] = bias
        _, accel, _ = learner.act(obs, mask, deterministic=True)
        assert (accel == end).all()
        save_checkpoint(tmp_path / "p.pt", learner, method="marl")
        _, accel = PolicyRunner.from_checkpoint(tmp_path / "p.pt").act(np.arange(4), obs, mask)
        assert (accel == end).all()


def test_the_untrained_policy_cruises():
    """Its mean action is 0 m/s^2 (the head's bias is offset by neutral_u), not the range's midpoint -1.5."""
    learner = build_learner("masac", TOY_LAYOUT, TOY_CONFIG, seed=0)
    _, accel, _ = learner.act(np.zeros((1, TOY_LAYOUT.dim), np.float32), np.ones((1, 3), bool), deterministic=True)
    assert abs(float(accel[0])) < 0.5


def test_a_checkpoint_of_the_old_symmetric_config_loads_and_acts_as_trained(tmp_path):
    old = {k: v for k, v in LearnerConfig().to_dict().items() if not k.startswith("accel_")}
    assert LearnerConfig.from_dict({**old, "a_max_mps2": 1.5}).accel_range == (-1.5, 1.5)
    with pytest.raises(ValueError, match="a_max_mps2"):
        LearnerConfig.from_dict({**old, "a_max_mps2": 1.5, "accel_min_mps2": -4.0})

    config = LearnerConfig(**{**TOY_CONFIG.to_dict(), "accel_min_mps2": -1.5, "accel_max_mps2": 1.5})
    learner = build_learner("masac", TOY_LAYOUT, config, seed=2)
    path = tmp_path / "old.pt"
    save_checkpoint(path, learner, method="marl")
    payload = torch.load(path, weights_only=True)  # rewrite its spec as 0.3.x wrote it: a_max_mps2, no range
    spec = json.loads(payload["spec"])
    for key in ("accel_min_mps2", "accel_max_mps2"):
        del spec["config"][key]
    spec["config"]["a_max_mps2"] = 1.5
    payload["spec"] = json.dumps(spec, sort_keys=True)
    torch.save(payload, path)

    assert load_checkpoint(path).spec.config.accel_range == (-1.5, 1.5)
    obs = np.random.default_rng(1).normal(size=(5, TOY_LAYOUT.dim)).astype(np.float32)
    mask = np.ones((5, 3), dtype=bool)
    _, accel = PolicyRunner.from_checkpoint(path).act(np.arange(5), obs, mask)
    with torch.no_grad():
        _, mean, _ = learner.actor(torch.from_numpy(obs).unsqueeze(1), torch.ones(5, 1, dtype=torch.bool),
                                   torch.ones(5, 3, dtype=torch.bool))
    np.testing.assert_allclose(accel, 1.5 * np.tanh(mean.numpy()), atol=1e-5)  # the 0.3.x mapping


# ------------------------------------------------------------------------------- item 6: collisions count
def test_crash_reward_is_the_worst_return_of_eqs_8_to_11():
    # Eq 9 at -1 and Eq 11 at -v_desired (30 m/s, Table 2) at every step, with w = 1 and γ = 0.95 (Table 2).
    assert crash_reward(TrustParams(), 0.95) == pytest.approx(-(1.0 + 30.0) / 0.05)
    with pytest.raises(ValueError):
        crash_reward(TrustParams(), 1.0)


def test_outcomes_end_a_crashed_agent_with_the_crash_reward():
    following = Decision(np.array([3, 5]), np.zeros((2, 1), np.float32), np.ones((2, 3), bool),
                         np.full((2, 1), -1), np.array([-0.5, -0.7]), np.zeros(2),
                         ended=np.array([4]), crash_reward=-620.0)
    reward, done = outcomes([3, 4, 5, 6], following)  # 4 crashed, 6 arrived at its destination
    assert reward.tolist() == [-0.5, -620.0, -0.7, 0.0]
    assert done.tolist() == [False, True, False, True]


def test_a_forced_collision_ends_both_cavs_with_the_crash_reward(monkeypatch):
    """Two CAVs released from SUMO's safety checks (speedMode 0) and driven into each other: both leave
    the simulation at the collision, and the next decision reports them done with the crash reward.
    The gate's realisable bound (at most IDM's acceleration) is lifted, as speedMode 0 lifts SUMO's."""
    import trustmarl_cli.control.learned as learned

    def unbounded(state, cav_index, params):
        return learned.AccelRange(*(np.full(cav_index.size, end) for end in (-np.inf, np.inf, np.inf)))

    monkeypatch.setattr(learned, "state_accel_range", unbounded)
    env = ArrayEnv(_env_job())
    decision = env.reset()
    vehicle = env.episode.session._sumo.vehicle
    plan_ids = env.episode.fleet.plan.vehicle_id
    rammer = victim = None
    crashed, seen_after = {}, set()
    while decision.slots.size:
        ids = [plan_ids[s] for s in decision.slots]
        if rammer is None and env.episode.stepper.time_s > 20.0:
            for veh_id in ids:
                lead = env.episode.session.leader(veh_id, 100.0)
                if lead is not None and lead[0] in ids and lead[1] > 5.0 and vehicle.getLaneID(veh_id).startswith("up"):
                    rammer, victim = veh_id, lead[0]
                    vehicle.setSpeedMode(rammer, 0)
                    vehicle.setSpeedMode(victim, 0)
                    break
        accel = np.zeros(decision.slots.size)
        for veh_id, value in ((rammer, 15.0), (victim, -15.0)):
            if veh_id in ids:
                accel[ids.index(veh_id)] = value
        keys = decision.slots.tolist()
        following = env.step(np.zeros(decision.slots.size, dtype=np.int64), accel)
        reward, done = outcomes(keys, following)
        for k, key in enumerate(keys):
            if key in following.ended.tolist():
                crashed[plan_ids[key]] = (float(reward[k]), bool(done[k]))
        if crashed:
            seen_after |= {plan_ids[s] for s in following.slots}
        decision = following
    env.close()
    assert rammer is not None
    worst = crash_reward(env.params.trust, LearnerConfig().gamma)
    assert {rammer, victim} <= set(crashed) and set(crashed.values()) == {(worst, True)}
    assert not seen_after & set(crashed)  # their trajectories ended: removed from the simulation
    assert _safety_stats(env)["n_collisions"] >= 1  # the training curves count it

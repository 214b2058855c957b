"""Replay holds what ran, and game plans hold for their step (issue 16, items 3 and 4), on the tiny network.

- The trainer stores the executed lateral index and the realised acceleration (v(t+Δ) − v(t))/Δ read back from
  SUMO, not the policy's proposal; they equal SUMO's own acceleration reading and differ from the proposal
  where SUMO's vType limit, its safe speed or a game intervened.
- A game's planned acceleration caps the policy's at every 0.1 s policy step until the next game step; the
  non-learned game methods command only at the game steps, with a hold of the whole step.
- `shield_share` is in [0, 1] for the learned methods (tests/test_learned_methods.py checks episodes and
  curves), NaN for the others, and results written before the column still conform and load.
"""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest
from fakes import fake_tables, make_job
from test_episode import _job

from trustmarl_cli.control import build_controller
from trustmarl_cli.control.params import CAV_MAX_DECEL, EpisodeParams
from trustmarl_cli.episode.loop import OpenEpisode, drive
from trustmarl_cli.learn.algos import build_learner
from trustmarl_cli.learn.config import LearnerConfig
from trustmarl_cli.learn.observation import OBSERVATION_LAYOUT
from trustmarl_cli.metrics.schema import TABLE_SCHEMAS
from trustmarl_cli.report.load import load_table
from trustmarl_cli.run import store
from trustmarl_cli.traffic import idm
from trustmarl_cli.train.curriculum import run_training_episode
from trustmarl_cli.train.env import ArrayEnv, pre_squash


def _tiny_job(method="trust-marl", interval=0.1, learned_games="gate-every-proposal", bound="safe"):
    return _job(method=method, penetration=70.0, density=1200, warmup_s=30, duration_s=40, max_drain_s=0,
                policy_decision_interval_s=interval, learned_games=learned_games, learned_accel_bound=bound)


class RecordingEnv(ArrayEnv):
    """An ArrayEnv that logs, per step, the proposals, whether it was a game step, the game's held caps, what
    the Decision reports as executed, and SUMO's own acceleration reading of the step after the decision."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.log: list[dict] = []

    def step(self, lateral_idx, accel):
        slots, speed = self._state.slot[self._cav_index], self._state.road.speed[self._cav_index]
        game_step = self._state.human is not None
        following = super().step(lateral_idx, accel)
        read = np.isin(slots, following.slots)  # still there, on a known lane, at the next decision
        # libsumo's getAcceleration of the last 0.1 s step: at a 0.1 s interval, the decision's own step
        sumo = np.where(read, self.episode.stepper.recorder.last_accelerations(slots), np.nan)
        self.log.append({"slots": slots, "speed": speed, "game_step": game_step,
                         "proposal": np.asarray(accel, dtype=float),
                         "lateral": np.asarray(lateral_idx), "cap": self.gate.cap_of(slots), "sumo": sumo,
                         "executed_lateral": following.executed_lateral,
                         "executed_accel": following.executed_accel})
        return following


def _column(log, name):
    return np.concatenate([row[name] for row in log])


def test_replay_holds_the_realised_accelerations_and_the_executed_lateral_codes():
    # No update: the buffer holds exactly the rows of the episode, in order. A range above the CAVs' vType
    # accel (idm.MAX_ACCEL) shows SUMO's clip; the default range ends at it.
    # The clip (0.4.4's mapping) sends proposals beyond the bound as the bound, so the clips show in what ran;
    # the range mapping's replay is tested in tests/test_action_mapping.py.
    config = LearnerConfig(replay_capacity=50_000, batch_size=16, warmup_steps=10**9, accel_max_mps2=1.5,
                           accel_mapping="clip")
    learner = build_learner("masac", OBSERVATION_LAYOUT, config, seed=0)
    env = RecordingEnv(_tiny_job(bound="idm"), config.max_neighbours, config.accel_range, accel_mapping="clip")
    stats = run_training_episode(env, learner)
    log, buffer = env.log, learner.buffer
    rows = buffer.total
    assert rows == sum(row["slots"].size for row in log) > 1000
    stored, stored_lateral = buffer.accel[:rows].astype(float), buffer.lateral[:rows].astype(np.int64)
    proposal, sumo, cap = _column(log, "proposal"), _column(log, "sumo"), _column(log, "cap")
    game_step = np.concatenate([np.full(row["slots"].size, row["game_step"]) for row in log])
    lo, hi = config.accel_range

    # What the env reported is what was stored, and it is SUMO's own reading, clipped into the action range.
    np.testing.assert_allclose(stored, _column(log, "executed_accel"), atol=1e-6)
    np.testing.assert_array_equal(stored_lateral, _column(log, "executed_lateral"))
    read = ~np.isnan(sumo)
    assert read.mean() > 0.95
    np.testing.assert_allclose(stored[read], np.clip(sumo[read], lo, hi), atol=1e-5)
    # raw_accel is the pre-squash value of the stored (executed) action, so a = mid + half tanh(u) gives it back.
    mid, half = (hi + lo) / 2, (hi - lo) / 2
    np.testing.assert_allclose(mid + half * np.tanh(buffer.raw_accel[:rows].astype(float)), stored, atol=1e-4)
    np.testing.assert_array_equal(buffer.raw_accel[:rows], pre_squash(stored.astype(np.float32), (lo, hi)))

    # The proposals are not what ran: SUMO clips to the vType's accel, the games cap, the safe speed brakes.
    assert np.all(stored[read & (proposal > idm.MAX_ACCEL + 0.1)] <= idm.MAX_ACCEL + 1e-3)
    assert (read & (proposal > idm.MAX_ACCEL + 0.1)).sum() > 50
    capped = read & (cap < proposal - 0.1)
    assert capped.sum() > 10  # a game planned braking or gap creation below the proposal
    assert cap[capped].min() >= -CAV_MAX_DECEL - 1e-9
    moving = _column(log, "speed") + cap * 0.1 > 0.0  # SUMO stops a vehicle at v = 0, not below
    assert np.all(stored[capped & moving] <= cap[capped & moving] + 1e-3)
    free = read & np.isnan(cap) & (proposal <= idm.MAX_ACCEL)  # no game, no vType clip: SUMO's safe speed
    assert (free & (stored < proposal - 0.1)).sum() > 10
    # Lateral: nothing but keep between game steps whatever was proposed; at game steps the game refuses some.
    lateral = _column(log, "lateral")
    assert (lateral[~game_step] != 0).any() and (stored_lateral[~game_step] == 0).all()
    assert ((lateral != 0) & (stored_lateral == 0) & game_step).any()
    assert ((lateral != 0) & (stored_lateral == lateral) & game_step).any()
    assert np.all(buffer.mask[np.arange(rows), stored_lateral])  # every stored index is an allowed action
    # The episode's statistics carry the share of shielded decisions.
    assert 0.0 < stats["shield_share"] < 1.0


class SpyingSession:
    """Wraps a SumoSession's `set_accelerations` to log (step count, ids, accelerations, hold)."""

    def __init__(self, session, stepper_of):
        self.calls: list[tuple[int, list[str], np.ndarray, float]] = []
        original = session.set_accelerations

        def spy(ids, accelerations, duration_s):
            self.calls.append((stepper_of().step_count, list(ids), np.array(accelerations, dtype=float), duration_s))
            original(ids, accelerations, duration_s)

        session.set_accelerations = spy


def test_a_game_cap_holds_at_every_policy_step_until_the_next_game_step():
    # every proposal a game (not only the ones MOBIL shares), so that many plans bind
    env = ArrayEnv(_tiny_job(interval=0.1, learned_games="every-proposal", bound="idm"), accel_mapping="clip")  # sent = asked
    decision = env.reset()
    stepper = env.episode.stepper
    spy = SpyingSession(env.episode.session, lambda: stepper)
    every = stepper.clock.human_every
    assert stepper.controller_every == 1 and every == 10  # ten policy steps per game step
    full = 1.0  # the policy asks for full throttle, bounded to what the CAV can realise: any lower command is a cap
    realised: dict[int, dict[int, float]] = {}  # step -> slot -> realised acceleration of that decision
    speeds: dict[int, dict[int, float]] = {}  # step -> slot -> speed at the decision
    asked: dict[int, dict[int, float]] = {}  # step -> slot -> the (realisable) acceleration the policy asked for
    while decision.slots.size:
        step, slots, speed = stepper.step_count, decision.slots, env._state.road.speed[env._cav_index]
        ask_left = decision.mask[:, 1].astype(np.int64)  # every change allowed is proposed: games to play
        ask = np.minimum(full, decision.accel_hi)
        assert np.all(decision.accel_lo <= np.minimum(decision.accel_hi, 0.0))
        decision = env.step(ask_left, ask)
        realised[step] = dict(zip(slots.tolist(), decision.executed_accel.tolist()))
        speeds[step] = dict(zip(slots.tolist(), speed.tolist()))
        asked[step] = dict(zip(slots.tolist(), ask.tolist()))
    env.close()
    slot_of = env.episode.fleet.slot_of
    sent: dict[int, dict[int, float]] = {}
    for step, ids, accel, _ in spy.calls:
        sent.setdefault(step, {}).update({slot_of[v]: a for v, a in zip(ids, accel.tolist())})
    held = 0
    for step in sorted(s for s in sent if s % every == 0):
        caps = {slot: a for slot, a in sent[step].items()
                if slot in asked.get(step, {}) and a < asked[step][slot] - 1e-9}
        for later in range(step + 1, step + every):  # the policy steps up to the next game step
            for slot, cap in caps.items():
                if slot in sent.get(later, {}):
                    assert sent[later][slot] == pytest.approx(min(cap, asked[later][slot])), (step, later, slot)
                    if speeds[later][slot] + 0.1 * cap > 0.0:  # SUMO stops a vehicle at v = 0, not below
                        assert realised[later][slot] <= cap + 1e-6  # SUMO ran no more than the cap
                    held += 1
    assert held > 50


@pytest.mark.parametrize("method", ["game-theory", "trust-sensitive-hv"])
def test_the_non_learned_game_methods_command_only_at_game_steps_for_the_whole_step(method):
    # 3 min at 1,500 veh/h: long and dense enough for a few dozen binding plans
    job = _job(method=method, penetration=70.0, density=1500, warmup_s=30, duration_s=150, max_drain_s=0)
    controller = build_controller(job.method, job.policy)
    params = EpisodeParams.for_scenario(job.scenario)
    controller.reset(job.seed, params)
    episode = OpenEpisode(job, None, getattr(controller, "decision_interval_s", None), params=params)
    with episode:
        spy = SpyingSession(episode.session, lambda: episode.stepper)
        drive(episode.stepper, controller)
    every = episode.stepper.clock.human_every
    assert sum(len(ids) for _, ids, _, _ in spy.calls) > 10
    # A plan sent at a game step is never replaced before the next one, and holds for the whole step.
    assert {step % every for step, _, _, _ in spy.calls} == {0}
    assert {hold for _, _, _, hold in spy.calls} == {job.scenario.decision_interval_s}
    # No policy, no proposal: shield_share is NaN for the non-learned methods.
    assert np.isnan(episode.tables()["episodes"].to_pandas().shield_share.iloc[0])


def test_results_written_before_shield_share_still_conform_and_load(tmp_path):
    job = make_job(method="human", penetration=0.0)
    paths = store.write_job_tables(tmp_path, job, fake_tables(job))
    episodes = pq.ParquetFile(paths["episodes"]).read()  # the file alone, no hive keys from its path
    old = episodes.drop(["shield_share"])  # an episodes file of 0.3.x (its footer's row counts kept)
    pq.write_table(old.replace_schema_metadata(episodes.schema.metadata), paths["episodes"])
    before = [name for name in TABLE_SCHEMAS["episodes"].names if name != "shield_share"]
    assert pq.read_schema(paths["episodes"]).names == before
    assert store.check_job(tmp_path, job).state == "finished"
    warnings: list[str] = []
    loaded = load_table(tmp_path, "episodes", warnings_out=warnings)
    assert warnings == [] and len(loaded) == 1 and np.isnan(loaded.shield_share.iloc[0])
    # A file that lacks another column is still foreign.
    pq.write_table(old.drop(["mean_delay_s"]), paths["episodes"])
    assert store.check_job(tmp_path, job).state == "damaged"

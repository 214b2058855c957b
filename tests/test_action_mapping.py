"""The learned policy's action becomes a position in its realisable range (learn/action.py, issue 28), and the
safety bound lets it run above its own IDM acceleration in SUMO.

Pure functions first (the affine map and its inverse, what the gate sends, the learners' differentiable map,
old configs still clipping, the on-policy learners' u of what ran), then a tiny SUMO episode: every CAV asks for
the top of its range; under the `safe` bound it runs that (few shielded decisions, none above the bound, well
above IDM where IDM holds back), under `idm` it runs IDM.
"""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
from fakes import fake_tables, make_job
from test_replay_executed import _tiny_job

from trustmarl_cli.control.learned import ActionMapping
from trustmarl_cli.learn.action import at_range_end, from_range, onto_range
from trustmarl_cli.learn.algos.base import sent_accel
from trustmarl_cli.learn.config import LearnerConfig
from trustmarl_cli.learn.networks import squash
from trustmarl_cli.metrics.authority import AUTHORITY_COLUMNS, AuthorityCounts
from trustmarl_cli.report.load import load_table
from trustmarl_cli.run import store
from trustmarl_cli.train.env import ArrayEnv, stored_raw_accel

RANGE = (-4.0, 1.0)


def test_the_action_range_maps_onto_the_realisable_range_and_back():
    lo, hi = np.array([-4.0, -2.0, -0.5, 0.0]), np.array([1.0, 0.0, -0.5, 0.3])
    np.testing.assert_allclose(onto_range(np.full(4, -4.0), lo, hi, RANGE), lo)
    np.testing.assert_allclose(onto_range(np.full(4, 1.0), lo, hi, RANGE), hi)
    np.testing.assert_allclose(onto_range(np.zeros(4), lo, hi, RANGE), lo + 0.8 * (hi - lo))  # 4/5 of the way
    wide = hi > lo
    a = onto_range(np.array([-3.0, 0.5, 0.0, -1.0]), lo, hi, RANGE)
    np.testing.assert_allclose(from_range(a[wide], lo[wide], hi[wide], RANGE), np.array([-3.0, 0.5, 0.0, -1.0])[wide])
    assert list(at_range_end(np.array([-3.95, -1.0, -0.5, 0.25]), lo, hi)) == [True, False, True, True]


def test_the_gate_sends_every_range_action_unclipped_and_the_clip_mapping_as_0_4_4():
    lo, hi = np.array([-4.0, -4.0, -1.0]), np.array([1.0, -0.2, 0.4])
    sent, at_bound = ActionMapping("range", RANGE).send(np.array([1.0, 0.0, -4.0]), lo, hi)
    np.testing.assert_allclose(sent, [1.0, -4.0 + 0.8 * 3.8, -1.0])
    assert list(at_bound) == [True, False, True]
    clipped, moved = ActionMapping("clip", RANGE).send(np.array([1.0, 0.0, -4.0]), lo, hi)
    np.testing.assert_allclose(clipped, [1.0, -0.2, -1.0])
    assert list(moved) == [False, True, True]
    # a bound beyond the action range is taken at the action range's end
    sent, _ = ActionMapping("range", RANGE).send(np.array([1.0]), np.array([-9.0]), np.array([5.0]))
    assert sent[0] == 1.0


def test_the_learners_value_the_mapped_action_with_its_slope():
    config = LearnerConfig()
    a = torch.tensor([0.0, -1.0, 1.0], requires_grad=True)
    lo, hi = torch.tensor([-4.0, -2.0, -float("inf")]), torch.tensor([1.0, 0.0, float("inf")])
    out = sent_accel(a, lo, hi, config)
    out.sum().backward()
    np.testing.assert_allclose(out.detach().numpy(), [0.0, -2.0 + 2.0 * 3.0 / 5.0, 1.0], atol=1e-6)
    np.testing.assert_allclose(a.grad.numpy(), [1.0, 2.0 / 5.0, 1.0])  # (hi - lo) / 5; no range: unchanged
    clip = LearnerConfig(accel_mapping="clip")
    b = torch.tensor([0.5], requires_grad=True)
    out = sent_accel(b, torch.tensor([-1.0]), torch.tensor([0.2]), clip)
    out.backward()
    assert float(out.detach()) == pytest.approx(0.2) and float(b.grad) == 1.0  # straight through


def test_configs_written_before_0_5_0_clip():
    old = {key: value for key, value in LearnerConfig().to_dict().items() if key != "accel_mapping"}
    assert LearnerConfig.from_dict(old).accel_mapping == "clip"
    assert LearnerConfig.from_dict(LearnerConfig().to_dict()).accel_mapping == "range"
    with pytest.raises(ValueError, match="accel_mapping"):
        LearnerConfig(accel_mapping="squash")


def test_the_on_policy_learners_score_the_u_that_maps_onto_what_ran():
    lo, hi = np.array([-4.0, -2.0, -0.5]), np.array([1.0, 0.5, -0.5])
    ran = np.array([-1.0, 0.1, -0.5])
    drawn = np.array([0.3, 0.3, 0.7], dtype=np.float32)
    u = stored_raw_accel(ran, lo, hi, drawn, RANGE, "range")
    np.testing.assert_allclose(onto_range(squash(u[:2].astype(float), RANGE), lo[:2], hi[:2], RANGE), ran[:2], atol=1e-5)
    assert u[2] == drawn[2]  # no width: the drawn u


def test_authority_counts_split_the_collection_window():
    counts = AuthorityCounts(warmup_s=10.0, end_s=20.0)
    counts.add_decision(5.0, np.array([True, True]), np.array([True, False]), np.array([True, False]),
                        np.array([True, False]))
    counts.add_decision(15.0, np.array([False, True]), np.array([False, False]), np.array([True, True]),
                        np.array([False, True]))
    counts.add_realised(5.0, np.array([1.0, np.nan]), np.array([0.0, 0.0]))
    counts.add_realised(15.0, np.array([0.5, -0.5]), np.array([0.0, 0.5]))
    window, whole = counts.collection_window(), counts.episode()
    assert window["bound_share"] == 0.5 and whole["bound_share"] == 0.75
    assert window["speed_cap_share"] == 0.0 and whole["speed_cap_share"] == 0.25
    assert window["accel_vs_idm_rms_mps2"] == pytest.approx(np.sqrt((0.25 + 1.0) / 2))
    assert whole["accel_vs_idm_rms_mps2"] == pytest.approx(np.sqrt((1.0 + 0.25 + 1.0) / 3))
    assert window["policy_lane_change_share"] == 0.5 and whole["policy_lane_change_share"] == pytest.approx(2 / 3)
    assert np.isnan(AuthorityCounts(0.0, 1.0).episode()["bound_share"])


def _top_of_the_range(bound: str) -> dict:
    env = ArrayEnv(_tiny_job(method="marl", interval=1.0, bound=bound), accel_mapping="range")
    decision = env.reset()
    try:
        while decision.slots.size:
            n = decision.slots.size
            decision = env.step(np.zeros(n, dtype=np.int64), np.full(n, RANGE[1]))
        stepper = env.episode.stepper
        return {"shield": stepper.shield.share, **stepper.authority.episode()}
    finally:
        env.close()


def test_under_the_safe_bound_a_cav_runs_above_its_idm_and_under_idm_it_does_not():
    safe, idm_bound = _top_of_the_range("safe"), _top_of_the_range("idm")
    # Both run what the gate sent (the top of each range) in most decisions ...
    assert safe["shield"] < 0.1 and idm_bound["shield"] < 0.15
    assert safe["bound_share"] == 1.0 == idm_bound["bound_share"]  # always at the top: reads 1, as it should
    # Under the safe bound most of that top is the speed cap (free flow), not all (followers held at the bound);
    # under IDM's bound the top is IDM's own acceleration nearly everywhere (its free-road term stays below the cap).
    assert 0.5 < safe["speed_cap_share"] < 0.98 and idm_bound["speed_cap_share"] < 0.2
    # ... but only the safe bound's top differs from the CAVs' own IDM acceleration.
    assert safe["accel_vs_idm_rms_mps2"] > 2.0 * idm_bound["accel_vs_idm_rms_mps2"]
    assert safe["accel_vs_idm_rms_mps2"] > 0.2


@pytest.mark.parametrize("dropped", [AUTHORITY_COLUMNS, ("shield_share", *AUTHORITY_COLUMNS)])
def test_results_written_before_the_authority_columns_still_conform_and_load(tmp_path, dropped):
    job = make_job(method="human", penetration=0.0)
    paths = store.write_job_tables(tmp_path, job, fake_tables(job))
    episodes = pq.ParquetFile(paths["episodes"]).read()
    old = episodes.drop(list(dropped))  # an episodes file of 0.4.x (or 0.3.x), its footer's row counts kept
    pq.write_table(old.replace_schema_metadata(episodes.schema.metadata), paths["episodes"])
    assert store.check_job(tmp_path, job).state == "finished"
    warnings: list[str] = []
    loaded = load_table(tmp_path, "episodes", warnings_out=warnings)
    assert warnings == [] and len(loaded) == 1
    assert all(np.isnan(loaded[name].iloc[0]) for name in dropped)
    # the columns out of their order are a foreign file
    shuffled = old.append_column(episodes.field(dropped[0]), episodes.column(dropped[0]))
    pq.write_table(shuffled.drop(["mean_delay_s"]), paths["episodes"])
    assert store.check_job(tmp_path, job).state == "damaged"


def test_the_report_summarises_the_authority_of_the_learned_rows_only():
    import pandas as pd

    from trustmarl_cli.report.build import authority_summary
    from trustmarl_cli.report.stats import ci_half_width

    nan = float("nan")
    episodes = pd.DataFrame({
        "method": ["trust-marl"] * 3 + ["human"] * 2, "penetration": [70.0] * 5, "density": [900.0] * 5,
        "seed": [0, 1, 2, 0, 1], "shield_share": [0.1, 0.2, 0.3, nan, nan], "bound_share": [0.1, 0.1, 0.4, nan, nan],
        "speed_cap_share": [0.0, 0.1, 0.2, nan, nan], "accel_vs_idm_rms_mps2": [0.5, 0.7, 0.6, nan, nan],
        "policy_lane_change_share": [0.0, 0.5, 1.0, nan, nan]})
    summary = authority_summary(episodes)
    assert list(summary["method"]) == ["trust-marl"] and summary["n_seeds"].iloc[0] == 3
    assert summary["bound_share_mean"].iloc[0] == pytest.approx(0.2)
    assert summary["accel_vs_idm_rms_mps2_ci_half_width"].iloc[0] == pytest.approx(ci_half_width([0.5, 0.7, 0.6]))
    # a results folder of 0.4.x: shield_share but no authority columns
    old = authority_summary(episodes.drop(columns=list(AUTHORITY_COLUMNS)))
    assert "shield_share_mean" in old.columns and "bound_share_mean" not in old.columns

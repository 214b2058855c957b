"""Training against deception (issue 29, item 4): perturbed trust in the training episodes of the scheduled stages,
read by both the observation and the games, drawn from the job's seed, resumed bit for bit, never in evaluation;
and the method aliases that put a second trust-marl row in one matrix (docs/decisions/adversarial_trust.md)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from pydantic import ValidationError
from test_learned_methods import _env_job, tiny_run
from typer.testing import CliRunner

import trustmarl_cli
from trustmarl_cli.cli import app
from trustmarl_cli.control import available_methods
from trustmarl_cli.errors import UnknownMethodError
from trustmarl_cli.episode.loop import run_episode
from trustmarl_cli.learn.observation import N_EGO, OBSERVATION_LAYOUT, SLOT_FEATURES, SLOTS
from trustmarl_cli.plan import expand_matrix
from trustmarl_cli.plan.cost import estimate_cpu_s
from trustmarl_cli.plan.training import expand_training
from trustmarl_cli.spec.load import load_matrix, load_training_matrix
from trustmarl_cli.spec.models import MatrixSpec
from trustmarl_cli.spec.training import AdversarialTrustSpec, TrainMatrixSpec
from trustmarl_cli.train.curriculum import TrainingRun, _trust_perturbation, train
from trustmarl_cli.train.env import ArrayEnv
from trustmarl_cli.train.jobs import job_dir
from trustmarl_cli.trust.perturbation import PerturbedTrust, TrustPerturbation, perturb_trust
from trustmarl_cli.trust.update import TrustView

ROOT = Path(__file__).resolve().parents[1]
TRUST_COLUMNS = [N_EGO + k * len(SLOT_FEATURES) + SLOT_FEATURES.index("trust") for k in range(len(SLOTS))]


# ---------------------------------------------------------------- the perturbation, pure


def test_the_perturbation_is_a_function_of_the_seed_the_pair_and_the_step():
    trust = np.linspace(0.0, 1.0, 500)
    i, j = np.arange(500), np.arange(500)[::-1] + 1000
    size = TrustPerturbation(std=0.2, flip_share=0.1)
    once = perturb_trust(trust, i, j, key=3, step=10, perturbation=size)
    assert np.array_equal(once, perturb_trust(trust, i, j, key=3, step=10, perturbation=size))
    assert ((once >= 0.0) & (once <= 1.0)).all()
    assert not np.array_equal(once, perturb_trust(trust, i, j, key=4, step=10, perturbation=size))  # another seed
    assert not np.array_equal(once, perturb_trust(trust, i, j, key=3, step=11, perturbation=size))  # another step


def test_a_flip_holds_for_the_episode_and_the_noise_is_drawn_at_every_step():
    trust = np.full(20_000, 0.8)
    i, j = np.arange(20_000), np.arange(20_000) + 7
    flips = TrustPerturbation(std=0.0, flip_share=0.1)
    at_1, at_2 = (perturb_trust(trust, i, j, key=1, step=step, perturbation=flips) for step in (1, 2))
    assert np.array_equal(at_1, at_2) and set(np.round(at_1, 12)) == {0.2, 0.8}
    assert abs(np.isclose(at_1, 0.2).mean() - 0.1) < 0.01
    noise = TrustPerturbation(std=0.05, flip_share=0.0)
    n_1, n_2 = (perturb_trust(np.full(20_000, 0.5), i, j, key=1, step=step, perturbation=noise) for step in (1, 2))
    assert abs(np.std(n_1 - 0.5) - 0.05) < 0.002 and abs(np.corrcoef(n_1, n_2)[0, 1]) < 0.03


def test_the_perturbed_view_reads_the_same_value_for_a_pair_however_often_it_is_asked():
    class Flat:
        tau, initial_trust = 0.4, 0.5

        @staticmethod
        def between(i, j):
            return np.full(np.asarray(i).shape, 0.5)

    view = PerturbedTrust(Flat(), slots=np.array([40, 41, 42]), key=9, step=5,
                          perturbation=TrustPerturbation(std=0.2, flip_share=0.1))
    both = view.between(np.array([0, 1, 2]), np.array([1, 2, 0]))
    assert view.between(np.array([1]), np.array([2]))[0] == both[1]
    assert (view.tau, view.initial_trust) == (0.4, 0.5)


# ---------------------------------------------------------------- the training option in the spec


def test_the_option_is_off_by_default_and_enters_the_job_id_only_when_set():
    plain = load_training_matrix(ROOT / "experiments" / "train" / "shipped.yaml")
    deception = load_training_matrix(ROOT / "experiments" / "train" / "deception.yaml")
    assert plain.adversarial_trust is None
    assert deception.adversarial_trust == AdversarialTrustSpec(std=0.2, flip_share=0.1, stages=("3", "4", "5"))
    assert deception.steps == plain.steps and deception.stage == plain.stage
    shipped_job = next(job for job in expand_training(plain, "v") if job.method == "trust-marl")
    (trained,) = expand_training(deception, "v")
    assert "adversarial_trust" not in shipped_job.model_dump(mode="json", exclude_none=True)
    assert trained.model_copy(update={"adversarial_trust": None}).job_id == shipped_job.job_id
    assert trained.job_id != shipped_job.job_id
    assert deception.publish_to == "policies/trust-marl-deception"
    ci = load_training_matrix(ROOT / "experiments" / "train" / "deception-ci.yaml")
    assert ci.expanded_lines() == deception.expanded_lines() and ci.steps < deception.steps
    assert (ci.adversarial_trust.std, ci.adversarial_trust.flip_share) == (0.2, 0.1)


@pytest.mark.parametrize("change, message", [
    ({"methods": ["trust-marl", "marl"]}, "only trust-marl reads"),
    ({"stage": "2"}, "names no stage this matrix trains"),
    ({"adversarial_trust": {"std": 0.0, "flip_share": 0.0}}, "nothing is perturbed"),
    ({"adversarial_trust": {"stages": ["3", "3"]}}, "duplicate"),
    ({"adversarial_trust": {"stages": ["curriculum"]}}, "adversarial_trust.stages"),
    ({"adversarial_trust": {"flip_share": 0.7}}, "flip_share"),
])
def test_a_bad_option_is_refused_when_the_matrix_loads(change, message):
    base = {"name": "d", "methods": ["trust-marl"], "seeds": [0], "adversarial_trust": {"stages": ["1"]},
            "stage": "1"}
    with pytest.raises(ValidationError, match=message):
        TrainMatrixSpec.model_validate({**base, **change})


def test_only_the_scheduled_stages_are_perturbed():
    (job,) = expand_training(load_training_matrix(ROOT / "experiments" / "train" / "deception.yaml"), "v")
    assert [stage for stage in "12345" if _trust_perturbation(job, stage) is not None] == ["3", "4", "5"]
    assert _trust_perturbation(job, "3") == TrustPerturbation(std=0.2, flip_share=0.1)
    plain = job.model_copy(update={"adversarial_trust": None})
    assert all(_trust_perturbation(plain, stage) is None for stage in "12345")


# ---------------------------------------------------------------- one place: observation and games


def _drive(env: ArrayEnv) -> list:
    """Every decision of the env's episode under 'keep the lane, no acceleration'."""
    decisions, decision = [], env.reset()
    while decision.slots.size:
        decisions.append(decision)
        decision = env.step(np.zeros(decision.slots.size, dtype=np.int64), np.zeros(decision.slots.size))
    env.close()
    return decisions


@pytest.fixture
def trust_readers(monkeypatch):
    """The trust view the learned methods' observation (Eq 14) and games (Eq 19) were handed, call by call."""
    import trustmarl_cli.control.learned as learned

    seen = {"observation": [], "games": []}
    observe, solve = learned.build_observations, learned.solve_games_fused

    def observation(road, accel, cav_index, is_cav, trust_between, *args):
        seen["observation"].append(trust_between.__self__)
        return observe(road, accel, cav_index, is_cav, trust_between, *args)

    def games(state, cav_index, params, trust, *args, **kwargs):
        seen["games"].append(trust)
        return solve(state, cav_index, params, trust, *args, **kwargs)

    monkeypatch.setattr(learned, "build_observations", observation)
    monkeypatch.setattr(learned, "solve_games_fused", games)
    return seen


def test_the_perturbed_trust_reaches_both_the_observation_and_the_games(trust_readers):
    size = TrustPerturbation(std=0.2, flip_share=0.1)
    perturbed = _drive(ArrayEnv(_env_job(), trust_perturbation=size))
    assert trust_readers["observation"] and trust_readers["games"]
    for reader in ("observation", "games"):
        assert all(isinstance(view, PerturbedTrust) and view.perturbation == size
                   for view in trust_readers[reader]), reader
    again = _drive(ArrayEnv(_env_job(), trust_perturbation=size))  # deterministic per seed
    assert all(np.array_equal(a.obs, b.obs) for a, b in zip(perturbed, again, strict=True))

    for seen in trust_readers.values():
        seen.clear()
    plain = _drive(ArrayEnv(_env_job()))
    assert all(isinstance(view, TrustView) for seen in trust_readers.values() for view in seen)
    # The first decision with a neighbour in an observation slot: the same traffic, other trust inputs.
    present = [N_EGO + k * len(SLOT_FEATURES) + SLOT_FEATURES.index("present") for k in range(len(SLOTS))]
    others = np.setdiff1d(np.arange(OBSERVATION_LAYOUT.dim), TRUST_COLUMNS)
    first = next(k for k, decision in enumerate(plain) if decision.obs[:, present].any())
    for mine, theirs in zip(perturbed[:first + 1], plain[:first + 1], strict=True):
        assert np.array_equal(mine.slots, theirs.slots) and np.array_equal(mine.obs[:, others], theirs.obs[:, others])
    assert not np.array_equal(perturbed[first].obs[:, TRUST_COLUMNS], plain[first].obs[:, TRUST_COLUMNS])


def test_evaluation_episodes_never_perturb(trust_readers):
    run_episode(_env_job())  # the shipped trust-marl policy on the env's traffic, as `trustmarl run` runs it
    assert trust_readers["observation"] and trust_readers["games"]
    assert all(isinstance(view, TrustView) for seen in trust_readers.values() for view in seen)


# ---------------------------------------------------------------- training: stages, seed, resume


def _adversarial_run(out: Path, stages: tuple[str, ...]) -> TrainingRun:
    run = tiny_run(out, "trust-marl", seed=5, steps=100)
    return TrainingRun(run.job.model_copy(update={"adversarial_trust": AdversarialTrustSpec(stages=stages)}), out)


def _curves(out: Path) -> pd.DataFrame:
    return pd.read_parquet(out / "training.parquet").drop(columns=["wall_s", "job_id"])


@pytest.fixture(scope="module")
def trainings(tmp_path_factory):
    """Stage 1 of the same tiny trust-marl training: plain, perturbed in another stage, and perturbed in stage 1."""
    root = tmp_path_factory.mktemp("adversarial")
    train(tiny_run(root / "plain", "trust-marl", seed=5, steps=100))
    train(_adversarial_run(root / "elsewhere", ("2",)))
    train(_adversarial_run(root / "here", ("1",)))
    return root


def test_a_stage_outside_the_schedule_trains_as_without_the_option(trainings):
    elsewhere = _curves(trainings / "elsewhere")
    assert not elsewhere.pop("trust_perturbed").any()
    assert elsewhere.equals(_curves(trainings / "plain"))
    assert (trainings / "elsewhere" / "policy.pt").read_bytes() == (trainings / "plain" / "policy.pt").read_bytes()


def test_a_scheduled_stage_trains_on_perturbed_trust(trainings):
    here = _curves(trainings / "here")
    assert here.pop("trust_perturbed").all()
    plain = _curves(trainings / "plain")
    assert not np.allclose(here.episode_reward, plain.episode_reward)
    assert (trainings / "here" / "policy.pt").read_bytes() != (trainings / "plain" / "policy.pt").read_bytes()


def test_an_interrupted_perturbed_training_resumes_bit_for_bit(trainings, tmp_path):
    run = _adversarial_run(tmp_path, ("1",))

    def stop(row):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(run, on_episode=stop)
    assert not (tmp_path / "stage1.pt").exists()
    train(_adversarial_run(tmp_path, ("1",)))  # the same command resumes
    for name in ("policy.pt", "stage1.pt", "training_state.pt", "progress.json"):
        assert (tmp_path / name).read_bytes() == (trainings / "here" / name).read_bytes(), name
    assert _curves(tmp_path).equals(_curves(trainings / "here"))


def test_the_ci_deception_matrix_trains_and_publishes_into_its_own_folder(tmp_path, monkeypatch):
    matrix = ROOT / "experiments" / "train" / "deception-ci.yaml"
    monkeypatch.chdir(tmp_path)  # publish_to is relative to the working directory
    result = CliRunner().invoke(app, ["train", str(matrix), "--jobs", "1", "--out", str(tmp_path / "t")])
    assert result.exit_code == 0, result.output
    (job,) = expand_training(load_training_matrix(matrix), trustmarl_cli.__version__)
    published = tmp_path / "training" / "deception-ci-policies" / "trust-marl"
    assert (published / "policy.pt").read_bytes() == (job_dir(tmp_path / "t", job) / "policy.pt").read_bytes()
    assert pd.read_parquet(published / "training.parquet").trust_perturbed.all()


# ---------------------------------------------------------------- two trust-marl rows in one evaluation matrix


def _matrix(**fields) -> MatrixSpec:
    base = {"name": "a", "methods": ["marl-gt", "trust-marl", "trust-marl-robust", "trust-marl-deception"],
            "penetrations": [50], "densities": [1200], "seeds": [0, 1], "scenario": {"warmup_s": 10, "duration_s": 20},
            "aliases": {"trust-marl-robust": {"method": "trust-marl", "scenario": {"trust": {"update": "asymmetric"}}},
                        "trust-marl-deception": {"method": "trust-marl"}}}
    return MatrixSpec.model_validate({**base, **fields})


def test_an_alias_is_a_row_of_its_own_driven_by_its_method():
    matrix = _matrix(variants=[{"name": "mix"}, {"name": "noisy", "drivers": {"accel_noise_mps2": 0.2}}])
    jobs = expand_matrix(matrix, "v", known_methods=available_methods())
    by = {(job.variant, job.method, job.seed): job for job in jobs}
    for variant in ("mix", "noisy"):
        plain, robust, deceived = (by[(variant, method, 0)] for method in
                                   ("trust-marl", "trust-marl-robust", "trust-marl-deception"))
        assert (plain.controller, robust.controller, deceived.controller) == (None, "trust-marl", "trust-marl")
        assert robust.controller_method == deceived.controller_method == plain.controller_method == "trust-marl"
        assert robust.scenario.trust.update == "asymmetric" and plain.scenario.trust.update == "ewma"
        assert robust.scenario.drivers == plain.scenario.drivers  # the variant's traffic, the alias's trust
        assert deceived.scenario == plain.scenario
        assert len({plain.job_id, robust.job_id, deceived.job_id}) == 3
        assert estimate_cpu_s(robust) == estimate_cpu_s(plain)  # costed as the method it runs
    # adding aliases leaves the other methods' jobs as they were
    without = _matrix(methods=["marl-gt", "trust-marl"], aliases=None,
                      variants=[{"name": "mix"}, {"name": "noisy", "drivers": {"accel_noise_mps2": 0.2}}])
    assert [j.job_id for j in expand_matrix(without, "v", known_methods=available_methods())] == [
        j.job_id for j in jobs if j.method in ("marl-gt", "trust-marl")]


@pytest.mark.parametrize("fields, message", [
    ({"methods": ["trust-marl"]}, "aliases.trust-marl-robust: not in methods"),
    ({"aliases": {"trust-marl-robust": {"method": "trust-marl-deception"},
                  "trust-marl-deception": {"method": "trust-marl"}}}, "is an alias"),
    ({"aliases": {"trust-marl-robust": {"method": "trust-marl", "scenario": {"trust": {"tau": 2}}},
                  "trust-marl-deception": {"method": "trust-marl"}}}, "aliases.trust-marl-robust.scenario.trust.tau"),
])
def test_a_bad_alias_is_refused_when_the_matrix_loads(fields, message):
    with pytest.raises(ValidationError, match=message):
        _matrix(**fields)


@pytest.mark.parametrize("aliases, message", [
    ({"marl": {"method": "trust-marl"}}, "aliases.marl: 'marl' is a registered method"),
    ({"trust-marl-x": {"method": "trust-marl-y"}}, "aliases.trust-marl-x.method: unknown method"),
])
def test_an_alias_must_name_a_registered_method_and_not_hide_one(aliases, message):
    matrix = _matrix(methods=["trust-marl", *aliases], aliases=aliases)
    with pytest.raises(UnknownMethodError, match=message):
        expand_matrix(matrix, "v", known_methods=available_methods())


def test_an_alias_loads_its_own_checkpoint_trained_for_its_method(tmp_path):
    from trustmarl_cli.control.learned import default_policy_path
    from trustmarl_cli.errors import CheckpointError
    from trustmarl_cli.plan.jobs import method_aliases
    from trustmarl_cli.run.inputs import resolve_policies

    matrix = _matrix()
    refs = resolve_policies(matrix.methods, {}, method_aliases(matrix))
    assert refs["trust-marl-deception"].path == str(default_policy_path("trust-marl"))
    other = tmp_path / "other.pt"
    other.write_bytes(default_policy_path("marl").read_bytes())
    with pytest.raises(CheckpointError, match="not 'trust-marl'"):
        resolve_policies(matrix.methods, {"trust-marl-deception": str(other)}, method_aliases(matrix))


def test_the_experiment_matrices_compare_the_plain_and_the_deception_trained_policy():
    full = load_matrix(ROOT / "experiments" / "robustness.yaml")
    assert full.policies == {"trust-marl-deception": "policies/trust-marl-deception/trust-marl/policy.pt"}
    jobs = expand_matrix(full, "v", known_methods=available_methods())
    assert len(jobs) == 5 * 9 * 5
    assert {job.variant for job in jobs} == {"default-mix", "aggressive-heavy", "deceptive-0.3", "accel-lane-150",
                                             "stochastic-humans"}
    for job in jobs:
        assert job.scenario.geometry.mainline_length_m == 10_000 and (job.penetration, job.density) == (50, 1200)
        assert job.scenario.trust.update == ("asymmetric" if job.method == "trust-marl-robust" else "ewma")
        assert job.scenario.trust.sharing == ("fleet" if job.method.endswith("-fleet") else "pairwise")

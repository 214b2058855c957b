"""`trust.update` in the scenario spec (issue 29, item 3): Eq 17 stays the default and every existing job id
stays as it was; the asymmetric update and its rates enter the id; bad input is one line naming the field; the
episode's trust parameters carry the selected update (docs/decisions/robust_trust.md)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from trustmarl_cli.control.params import EpisodeParams
from trustmarl_cli.errors import SpecError
from trustmarl_cli.spec import load_matrix
from trustmarl_cli.spec.models import JobSpec, ScenarioSpec

MATRIX_HEAD = "name: m\nmethods: [human]\npenetrations: [70]\ndensities: [900]\nseeds: [0]\n"
# TrustSpec's keys before the robust update existed: a default spec must dump exactly these
TRUST_KEYS_BEFORE = {"initial_trust", "alpha_hat", "tau", "uniform_cooperation_factor", "evidence"}


def load_trust(tmp_path: Path, trust_yaml: str):
    path = tmp_path / "m.yaml"
    path.write_text(MATRIX_HEAD + "scenario:\n  trust:\n" + trust_yaml)
    return load_matrix(path)


def job(scenario: ScenarioSpec) -> JobSpec:
    return JobSpec(method="trust-sensitive-hv", penetration=70, density=900, seed=3, scenario=scenario,
                   code_version="t")


def test_a_default_scenario_dumps_exactly_without_the_new_keys():
    for dump in (ScenarioSpec().model_dump(mode="json", exclude_none=True), ScenarioSpec().model_dump(mode="json"),
                 ScenarioSpec().model_dump()):
        assert set(dump["trust"]) == TRUST_KEYS_BEFORE
    # update: ewma written out is the same spec, the same dump and the same job id as leaving it out
    written = ScenarioSpec.model_validate({"trust": {"update": "ewma"}})
    assert written == ScenarioSpec()
    assert written.model_dump(mode="json") == ScenarioSpec().model_dump(mode="json")
    assert job(written).job_id == job(ScenarioSpec()).job_id
    assert job(written).scenario_hash == job(ScenarioSpec()).scenario_hash


def test_every_experiment_matrix_without_the_robust_update_dumps_without_the_new_keys():
    """A matrix of experiments/ whose scenario does not select the robust update gains no key: its job ids are
    the ones it had."""
    matrices = sorted((Path(__file__).resolve().parent.parent / "experiments").glob("*.yaml"))
    assert matrices
    for path in matrices:
        raw = yaml.safe_load(path.read_text()) or {}
        if ((raw.get("scenario") or {}).get("trust") or {}).get("update", "ewma") != "ewma":
            continue
        trust = load_matrix(path).scenario.model_dump(mode="json", exclude_none=True)["trust"]
        assert "update" not in trust and "asymmetric" not in trust, path.name


def test_the_asymmetric_update_and_its_rates_enter_the_job_id():
    plain = job(ScenarioSpec())
    robust = job(ScenarioSpec.model_validate({"trust": {"update": "asymmetric"}}))
    # left out, the rates are written out with their defaults, so that they are part of the id
    assert robust.scenario.model_dump(mode="json")["trust"]["asymmetric"] == {"alpha_up": 0.3, "alpha_down": 0.9}
    explicit = job(ScenarioSpec.model_validate(
        {"trust": {"update": "asymmetric", "asymmetric": {"alpha_up": 0.3, "alpha_down": 0.9}}}))
    other = job(ScenarioSpec.model_validate({"trust": {"update": "asymmetric", "asymmetric": {"alpha_down": 0.8}}}))
    assert robust.job_id == explicit.job_id
    assert len({plain.job_id, robust.job_id, other.job_id}) == 3
    assert len({plain.scenario_hash, robust.scenario_hash, other.scenario_hash}) == 3
    for spec in (robust, other):  # a job's spec written to _jobs/ reads back to the same id
        assert JobSpec.model_validate_json(spec.model_dump_json()).job_id == spec.job_id


@pytest.mark.parametrize(("trust_yaml", "message"), [
    ("    update: median\n", "scenario.trust.update: Input should be 'ewma' or 'asymmetric'"),
    ("    update: asymmetric\n    asymmetric: {alpha_down: 1.2}\n",
     "scenario.trust.asymmetric.alpha_down: Input should be less than 1"),
    ("    update: asymmetric\n    asymmetric: {alpha_up: 0}\n",
     "scenario.trust.asymmetric.alpha_up: Input should be greater than 0"),
    ("    update: asymmetric\n    asymmetric: {alpha: 0.5}\n", "scenario.trust.asymmetric.alpha: Extra inputs"),
    ("    asymmetric: {alpha_up: 0.2}\n",
     "scenario.trust.asymmetric: set only with update: asymmetric (update is ewma;"),
])
def test_bad_update_input_is_one_line_naming_the_field(tmp_path, trust_yaml, message):
    with pytest.raises(SpecError) as caught:
        load_trust(tmp_path, trust_yaml)
    text = str(caught.value)
    assert "\n" not in text
    assert message in text, text


def test_the_episode_parameters_carry_the_selected_update(tmp_path):
    default = EpisodeParams.for_scenario(ScenarioSpec()).trust
    assert default.update == "ewma" and default.alpha_hat == 0.6
    robust = load_trust(tmp_path, "    update: asymmetric\n    asymmetric: {alpha_up: 0.25, alpha_down: 0.95}\n")
    trust = EpisodeParams.for_scenario(robust.scenario).trust
    assert (trust.update, trust.alpha_up, trust.alpha_down) == ("asymmetric", 0.25, 0.95)


def test_a_sweep_over_the_update_compares_eq17_with_the_asymmetric_update():
    """`sweep: {trust.update: [ewma, asymmetric]}` (spec/variants.py): the ewma point is the plain scenario; an
    override back to ewma from an asymmetric base clears the rates with `asymmetric: null`."""
    from trustmarl_cli.spec.models import MatrixSpec

    base = dict(name="m", methods=["human"], penetrations=[50], densities=[900], seeds=[0])
    swept = MatrixSpec.model_validate({**base, "sweep": {"trust.update": ["ewma", "asymmetric"]}})
    points = {point.label: point.scenario for point in swept.scenario_points()}
    assert points["update=ewma"] == ScenarioSpec()
    assert points["update=asymmetric"].trust.asymmetric.alpha_down == 0.9
    back = MatrixSpec.model_validate({**base, "scenario": {"trust": {"update": "asymmetric"}},
                                      "variants": {"eq17": {"trust": {"update": "ewma", "asymmetric": None}}}})
    assert back.scenario_points()[0].scenario == ScenarioSpec()


def test_trust_sharing_keeps_every_pairwise_job_id_and_fleet_enters_it(tmp_path):
    """`trust.sharing` (docs/decisions/trust_sharing.md): pairwise, the default, is left out of the dump, so every
    job id stays; fleet enters the id and the episode's parameters; a bad value is one line naming the field."""
    written = ScenarioSpec.model_validate({"trust": {"sharing": "pairwise"}})
    assert written == ScenarioSpec() and job(written).job_id == job(ScenarioSpec()).job_id
    assert "sharing" not in written.model_dump(mode="json")["trust"]
    fleet = load_trust(tmp_path, "    sharing: fleet\n").scenario
    assert fleet.model_dump(mode="json")["trust"]["sharing"] == "fleet"
    assert job(fleet).job_id != job(ScenarioSpec()).job_id
    assert JobSpec.model_validate_json(job(fleet).model_dump_json()).job_id == job(fleet).job_id
    assert EpisodeParams.for_scenario(fleet).trust.sharing == "fleet"
    assert EpisodeParams.for_scenario(ScenarioSpec()).trust.sharing == "pairwise"
    with pytest.raises(SpecError) as caught:
        load_trust(tmp_path, "    sharing: v2v\n")
    assert "\n" not in str(caught.value)
    assert "scenario.trust.sharing: Input should be 'pairwise' or 'fleet'" in str(caught.value)

"""Matrix validation: every bad input is one line that names its field (or the file)."""

from __future__ import annotations

import pytest

from trustmarl_cli.errors import SpecError
from trustmarl_cli.spec.load import load_matrix

VALID = """\
name: quick
methods: [human, rule-based]
penetrations: [0, 30, 70, 100]
densities: [300, 600, 900]
seeds: [0, 1]
scenario: {warmup_s: 300, duration_s: 900}
"""


def _load(tmp_path, text):
    path = tmp_path / "matrix.yaml"
    path.write_text(text)
    return load_matrix(path)


def _error(tmp_path, text) -> str:
    with pytest.raises(SpecError) as info:
        _load(tmp_path, text)
    message = str(info.value)
    assert "\n" not in message
    return message


def test_the_issue_example_is_valid(tmp_path):
    matrix = _load(tmp_path, VALID)
    assert matrix.penetrations == [0, 30, 70, 100]
    assert matrix.scenario.warmup_s == 300


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ("seeds: [0, 1]", "seeds: [0, 1]\nbogus: 1", "bogus"),
        ("{warmup_s: 300,", "{warmup_seconds: 300,", "scenario.warmup_seconds"),
        ("densities: [300, 600, 900]", "densities: [300, fast, 900]", "densities[1]"),
        ("name: quick", "name: [quick]", "name"),
        ("penetrations: [0, 30, 70, 100]", "penetrations: [0, 130]", "penetrations[1]"),
        ("densities: [300, 600, 900]", "densities: [-5]", "densities[0]"),
        ("seeds: [0, 1]", "seeds: []", "seeds"),
    ],
)
def test_validation_errors_name_the_field(tmp_path, old, new, field):
    assert old in VALID
    message = _error(tmp_path, VALID.replace(old, new))
    assert f"{field}: " in message
    assert "matrix.yaml" in message


def test_duplicate_entries_name_the_axis(tmp_path):
    assert "seeds has duplicate entries" in _error(tmp_path, VALID.replace("seeds: [0, 1]", "seeds: [1, 1]"))


def test_malformed_yaml_names_the_file_and_line(tmp_path):
    message = _error(tmp_path, VALID.replace("seeds: [0, 1]", "seeds: [0, 1"))
    assert "matrix.yaml" in message and "malformed YAML" in message and "line" in message


def test_missing_file_names_the_path(tmp_path):
    with pytest.raises(SpecError, match="nowhere.yaml"):
        load_matrix(tmp_path / "nowhere.yaml")


def test_the_learned_methods_decide_at_the_game_step_unless_told_otherwise(tmp_path):
    from trustmarl_cli.spec.models import ScenarioSpec
    from trustmarl_cli.spec.training import TrainingEpisodeSpec

    assert ScenarioSpec().policy_decision_interval_s == ScenarioSpec().decision_interval_s == 1.0
    assert ScenarioSpec(decision_interval_s=0.5).policy_decision_interval_s == 0.5  # follows the game step
    assert ScenarioSpec(policy_decision_interval_s=0.1).policy_decision_interval_s == 0.1
    assert TrainingEpisodeSpec().decision_interval_s == 1.0
    for interval in (0.5, 0.1):
        assert _load(tmp_path, VALID.replace("duration_s: 900}", f"duration_s: 900, policy_decision_interval_s: "
                                             f"{interval}}}")).scenario.policy_decision_interval_s == interval
    message = _error(tmp_path, VALID.replace("duration_s: 900}", "duration_s: 900, policy_decision_interval_s: 0.3}"))
    assert "policy_decision_interval_s must be a whole number of steps" in message
    with pytest.raises(ValueError, match="dividing the 1 s game step"):
        TrainingEpisodeSpec(decision_interval_s=0.3)

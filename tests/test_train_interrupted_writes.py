"""A training killed between two of its writes resumes to the same checkpoints (issue 15).

An episode boundary writes four files one after the other (curves, policy,
training state, progress), each atomically (files.atomic_write). A crash can
fall between any two; the same command then resumes and must end with the
files an uninterrupted training writes. Mirrors the Ctrl-C resume test in
test_learned_methods.py, with its tiny settings.
"""

from __future__ import annotations

from pathlib import Path

import pyarrow.parquet as pq
import pytest
from test_learned_methods import tiny_run

from trustmarl_cli import files
from trustmarl_cli.learn import checkpoint
from trustmarl_cli.train import curriculum
from trustmarl_cli.train.curriculum import train

SEED, STEPS = 5, 100
FINAL_FILES = ("policy.pt", "stage1.pt", "training_state.pt", "progress.json")


class Crash(BaseException):
    """The process dies here: nothing may catch it (not an Exception)."""


@pytest.fixture(scope="module")
def whole(tmp_path_factory) -> Path:
    """The uninterrupted training."""
    out = tmp_path_factory.mktemp("whole")
    train(tiny_run(out, "marl", seed=SEED, steps=STEPS))
    return out


def _crash_after(monkeypatch, name: str, occurrence: int) -> list[str]:
    """Make the `occurrence`-th completed write of the file `name` the last thing the process does."""
    real, written = files.atomic_write, []

    def write_then_maybe_crash(path, write, **options):
        real(path, write, **options)
        written.append(Path(path).name)
        if written.count(name) == occurrence and Path(path).name == name:
            raise Crash(f"killed after writing {name} #{occurrence}")

    for module in (files, checkpoint, curriculum):  # wherever the training finds it
        if hasattr(module, "atomic_write"):
            monkeypatch.setattr(module, "atomic_write", write_then_maybe_crash)
    return written


def _curves(out: Path):
    return pq.read_table(out / "training.parquet").to_pandas().drop(columns=["wall_s"])  # the one clock column


# A crash between the training state and progress.json must not repeat an episode on a learner that
# already trained on it: the state carries its own progress (one commit point), which the resume reads.
@pytest.mark.parametrize("name", ["training.parquet", "policy.pt", "training_state.pt", "progress.json"],
                         ids=lambda name: f"after-{name}")
def test_a_crash_between_writes_resumes_to_the_same_checkpoints(tmp_path, monkeypatch, whole, name):
    # The second episode boundary: the first one's checkpoints exist, so the resume loads a training state.
    written = _crash_after(monkeypatch, name, occurrence=2)
    run = tiny_run(tmp_path, "marl", seed=SEED, steps=STEPS)
    with pytest.raises(Crash):
        train(run)
    assert written.count(name) == 2 and written[-1] == name, written
    assert not (tmp_path / "stage1.pt").exists(), "the crash came before the end of the stage"
    assert not list(tmp_path.glob(".*")), "atomic writes leave no temporary file"
    monkeypatch.undo()

    train(tiny_run(tmp_path, "marl", seed=SEED, steps=STEPS))  # the same command resumes
    for final in FINAL_FILES:
        assert (tmp_path / final).read_bytes() == (whole / final).read_bytes(), final
    assert _curves(tmp_path).equals(_curves(whole))

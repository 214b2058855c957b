"""Checkpoints: policy checkpoints (network weights + a JSON spec) and training-resume
checkpoints (plus optimizers, the replay buffer, counters and RNG states).

Files are written atomically (files.atomic_write: a hidden temporary file in the same folder, fsync,
rename, fsync of the folder) and read with torch's weights-only loader. `checkpoint_hash` is the
sha256 of the file bytes, which jobs carry so that a changed policy changes the job id. Every
problem on load is a one-line `CheckpointError` naming the file.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import torch

import trustmarl_cli
from trustmarl_cli.errors import CheckpointError
from trustmarl_cli.files import atomic_write
from trustmarl_cli.learn.algos import ALGORITHMS, Learner, build_learner
from trustmarl_cli.learn.config import LearnerConfig, ObservationLayout

FORMAT = "trustmarl-checkpoint/1"
POLICY, TRAINING = "policy", "training"


@dataclass(frozen=True)
class CheckpointSpec:
    """What a checkpoint is: the JSON part of the file."""

    method: str  # registered method the policy serves (e.g. "trust-marl")
    algorithm: str  # learner ("masac", "maddpg", "mappo", "maa2c")
    layout: ObservationLayout
    stage: str  # curriculum stage ("1".."5", or a free label)
    env_steps: int  # decision steps trained on
    updates: int  # gradient updates (off-policy) or rollouts (on-policy)
    seed: int
    code_version: str  # trustmarl_cli.__version__ that wrote it
    config: LearnerConfig
    kind: str = POLICY  # POLICY or TRAINING

    def to_dict(self) -> dict:
        return {"format": FORMAT, "kind": self.kind, "method": self.method, "algorithm": self.algorithm,
                "layout_id": self.layout.layout_id, "obs_dim": self.layout.dim, "layout": self.layout.to_dict(),
                "stage": self.stage, "env_steps": self.env_steps, "updates": self.updates, "seed": self.seed,
                "code_version": self.code_version, "config": self.config.to_dict()}

    @staticmethod
    def from_dict(d: dict) -> CheckpointSpec:
        return CheckpointSpec(method=str(d["method"]), algorithm=str(d["algorithm"]),
                              layout=ObservationLayout.from_dict(d["layout"]), stage=str(d["stage"]),
                              env_steps=int(d["env_steps"]), updates=int(d["updates"]), seed=int(d["seed"]),
                              code_version=str(d["code_version"]), config=LearnerConfig.from_dict(d["config"]),
                              kind=str(d["kind"]))


@dataclass(frozen=True)
class Checkpoint:
    path: Path
    spec: CheckpointSpec
    state: dict  # POLICY: network state dicts; TRAINING: Learner.training_state()
    progress: dict | None = None  # TRAINING: where the training stood when it was written (train.curriculum.Progress)


def _spec_of(learner: Learner, method: str, stage, kind: str) -> CheckpointSpec:
    return CheckpointSpec(method=method, algorithm=learner.algorithm, layout=learner.layout, stage=str(stage),
                          env_steps=learner.env_steps, updates=learner.updates, seed=learner.seed,
                          code_version=trustmarl_cli.__version__, config=learner.config, kind=kind)


def save_checkpoint(path, learner: Learner, *, method: str, stage="1") -> str:
    """Write a policy checkpoint (weights + spec); returns its `checkpoint_hash`."""
    path = Path(path)
    spec = _spec_of(learner, method, stage, POLICY)
    payload = {"spec": json.dumps(spec.to_dict(), sort_keys=True), "state": learner.state_dict()}
    atomic_write(path, lambda handle: torch.save(payload, handle))
    return checkpoint_hash(path)


def save_training_state(path, learner: Learner, *, method: str, stage="1", progress: dict | None = None) -> str:
    """Write a training-resume checkpoint (weights, optimizers, buffer, counters, RNG states).

    `progress` goes into the same file: the state and where the training stood then are one commit
    point, so a crash between two writes can never pair a state with another episode's progress.
    """
    path = Path(path)
    spec = _spec_of(learner, method, stage, TRAINING)
    payload = {"spec": json.dumps(spec.to_dict(), sort_keys=True), "state": learner.training_state(),
               "progress": json.dumps(progress, sort_keys=True)}
    atomic_write(path, lambda handle: torch.save(payload, handle))
    return checkpoint_hash(path)


def checkpoint_hash(path) -> str:
    """sha256 of the checkpoint file's bytes (hex)."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def load_checkpoint(path, expect_method: str | None = None, expect_layout: ObservationLayout | None = None,
                    expect_algorithm: str | None = None, kind: str = POLICY) -> Checkpoint:
    """Read and check a checkpoint; CheckpointError (one line, naming the file) when it is missing,
    unreadable, of another kind, observation layout, method or algorithm."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path}: no such file")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
        spec = CheckpointSpec.from_dict(json.loads(payload["spec"]))
        state = payload["state"]
        progress = json.loads(payload["progress"]) if "progress" in payload else None
        if not isinstance(state, dict):
            raise TypeError("state is not a dict")
    except Exception as exc:  # torch, zip, pickle, JSON and key errors alike: the file is not usable
        reason = str(exc).strip().splitlines()[0][:120] if str(exc).strip() else ""
        raise CheckpointError(f"checkpoint {path}: unreadable or corrupted ({type(exc).__name__}"
                              f"{': ' + reason if reason else ''})") from None
    if spec.kind != kind:
        raise CheckpointError(f"checkpoint {path}: is a {spec.kind} checkpoint, expected a {kind} checkpoint")
    if spec.algorithm not in ALGORITHMS:
        raise CheckpointError(f"checkpoint {path}: unknown algorithm '{spec.algorithm}'")
    if expect_layout is not None and spec.layout.layout_id != expect_layout.layout_id:
        raise CheckpointError(
            f"checkpoint {path}: observation layout {spec.layout.layout_id} ({spec.layout.dim} features) does not "
            f"match this code's {expect_layout.layout_id} ({expect_layout.dim} features); retrain the policy")
    if expect_method is not None and spec.method != expect_method:
        raise CheckpointError(f"checkpoint {path}: trained for method '{spec.method}', not '{expect_method}'")
    if expect_algorithm is not None and spec.algorithm != expect_algorithm:
        raise CheckpointError(f"checkpoint {path}: trained with algorithm '{spec.algorithm}', "
                              f"not '{expect_algorithm}'")
    return Checkpoint(path, spec, state, progress)


def learner_from_checkpoint(checkpoint: Checkpoint) -> Learner:
    """A learner with the checkpoint's weights (policy) or its whole training state (training)."""
    spec = checkpoint.spec
    learner = build_learner(spec.algorithm, spec.layout, spec.config, spec.seed)
    try:
        if spec.kind == TRAINING:
            learner.load_training_state(checkpoint.state)
        else:
            learner.load_state_dict(checkpoint.state)
            learner.env_steps, learner.updates = spec.env_steps, spec.updates
    except (KeyError, RuntimeError, ValueError, TypeError) as exc:
        raise CheckpointError(f"checkpoint {checkpoint.path}: weights do not fit the {spec.algorithm} networks "
                              f"({type(exc).__name__})") from None
    return learner

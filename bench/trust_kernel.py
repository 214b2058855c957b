"""Micro-benchmark: the trust observer's step and the rewards of one decision step, reference against fused.

Three pure parts of the 1 s decision step, each timed as reference and fused kernel on the same
states, recorded at every decision step of a short real episode (by default on the 1.5 km test network):

    role evidence   trust_roles.role_evidence  vs trust_kernel.role_evidence_fused     (Eq 18, four roles)
    Eq 17 update    trust_roles.update_by_role vs trust_kernel.update_in_order
    rewards         rewards.step_rewards       vs rewards_kernel.step_rewards_fused    (N_i, Eqs 7-13)

and, in the episode itself, the whole `TrustObserver.observe` with the reference parts and with the
fused ones, call by call on the same observer state (the reference runs on a copy). Every output is
checked equal bit for bit. Prints the median µs per call and the numpy operations per call.

    .venv/bin/python bench/trust_kernel.py
    .venv/bin/python bench/trust_kernel.py --method trust-sensitive-hv --penetration 50 --density 1200
    .venv/bin/python bench/trust_kernel.py --network paper --duration 300   # 50-150 vehicles a step

"numpy operations" are counted by bench/numpy_ops.py: ufunc calls (array operators included), array
functions and indexing that reach numpy from Python.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import time

import numpy as np

from trustmarl_cli.episode import stepper, trust_observer
from trustmarl_cli.episode.trust_kernel import role_evidence_fused, update_in_order
from trustmarl_cli.episode.trust_roles import role_evidence, update_by_role
from trustmarl_cli.trust.rewards import step_rewards
from trustmarl_cli.trust.rewards_kernel import step_rewards_fused
from trustmarl_cli.trust.update import PairMemory
from numpy_ops import count_numpy_operations

PARTS = {
    "role evidence": (role_evidence, role_evidence_fused),
    "Eq 17 update": (update_by_role, update_in_order),
    "rewards": (step_rewards, step_rewards_fused),
}


def _same(got, want) -> bool:
    """Equal bit for bit (NaN where NaN), dtypes included, field by field for dataclasses."""
    if dataclasses.is_dataclass(got):
        return all(_same(getattr(got, f.name), getattr(want, f.name)) for f in dataclasses.fields(got)
                   if isinstance(getattr(got, f.name), np.ndarray))
    return got.dtype == want.dtype and np.array_equal(got, want, equal_nan=got.dtype.kind == "f")


class Recorder:
    """Wraps the three parts in the stepper and observer modules: records their arguments, and times the whole
    `TrustObserver.observe` with the reference parts (on a copy of the observer) and with the fused ones."""

    def __init__(self):
        self.calls = {name: [] for name in PARTS}
        self.observe_ns = {"reference": [], "fused": []}
        self.observe_equal = True

    def install(self):
        original_observe = trust_observer.TrustObserver.observe
        recorder = self

        def role(*args):
            recorder.calls["role evidence"].append(copy.deepcopy(args))
            return role_evidence_fused(*args)

        def update(memory, *args):
            recorder.calls["Eq 17 update"].append(args)  # replayed on copies of the episode's final memory
            return update_in_order(memory, *args)

        def rewards(*args):
            recorder.calls["rewards"].append(args)  # the view reads the final memory: the same for both
            return step_rewards_fused(*args)

        def run(parts, observer, args):
            trust_observer.role_evidence_fused, trust_observer.update_in_order = parts
            start = time.perf_counter_ns()
            out = original_observe(observer, *args)
            return out, time.perf_counter_ns() - start

        def observe(observer, *args):
            run((role, update), copy.deepcopy(observer), args)  # records the parts' arguments, not timed
            reference, reference_ns = run((role_evidence, update_by_role), copy.deepcopy(observer), args)
            fused, fused_ns = run((role_evidence_fused, update_in_order), observer, args)
            recorder.observe_ns["reference"].append(reference_ns)
            recorder.observe_ns["fused"].append(fused_ns)
            recorder.observe_equal &= _same(fused, reference)
            return fused

        saved = (trust_observer.role_evidence_fused, trust_observer.update_in_order, stepper.step_rewards_fused,
                 trust_observer.TrustObserver.observe)
        stepper.step_rewards_fused, trust_observer.TrustObserver.observe = rewards, observe
        return saved

    @staticmethod
    def uninstall(saved):
        (trust_observer.role_evidence_fused, trust_observer.update_in_order, stepper.step_rewards_fused,
         trust_observer.TrustObserver.observe) = saved


NETWORKS = {"tiny": "1.5 km network", "paper": "paper network"}


def record_episode(method: str, penetration: float, density_vph: float, seed: int, duration_s: float,
                   network: str = "tiny"):
    """Run one episode (the tests' 1.5 km network, or the paper's), recording every call of the three parts."""
    from trustmarl_cli.episode.loop import run_episode
    from trustmarl_cli.spec import GeometrySpec, JobSpec, ScenarioSpec

    geometry = (GeometrySpec(mainline_length_m=1500, merge_position_m=600, ramp_length_m=300) if network == "tiny"
                else GeometrySpec())
    job = JobSpec(method=method, penetration=penetration, density=density_vph, seed=seed, code_version="bench",
                  scenario=ScenarioSpec(geometry=geometry, warmup_s=60 if network == "tiny" else 300,
                                        duration_s=duration_s, max_drain_s=200))
    recorder, memory = Recorder(), []
    original_init = trust_observer.TrustObserver.__init__

    def keep(observer, *args, **kwargs):
        original_init(observer, *args, **kwargs)
        memory.append(observer.memory)

    trust_observer.TrustObserver.__init__ = keep
    saved = recorder.install()
    try:
        run_episode(job)
    finally:
        recorder.uninstall(saved)
        trust_observer.TrustObserver.__init__ = original_init
    return recorder, memory[-1]


def _arguments(name: str, call, memory: PairMemory):
    return (memory, *call) if name == "Eq 17 update" else call


def median_us(name: str, calls, memory: PairMemory, repeat: int) -> tuple[dict[str, float], bool]:
    """Median wall time of one call of the reference and the fused part [µs], and whether all outputs agree.

    The two alternate call by call, so a busy machine slows both alike; the update runs on one copy of the
    episode's final memory each (they stay equal while the outputs do).
    """
    reference, fused = PARTS[name]
    memories = {"reference": copy.deepcopy(memory), "fused": copy.deepcopy(memory)}
    times, equal = {"reference": [], "fused": []}, True
    for call in calls:
        for _ in range(repeat):
            out = {}
            for label, fn in (("reference", reference), ("fused", fused)):
                args = _arguments(name, call, memories[label])
                start = time.perf_counter_ns()
                out[label] = fn(*args)
                times[label].append(time.perf_counter_ns() - start)
            equal &= _same(out["fused"], out["reference"])
    return {label: float(np.median(t)) / 1e3 for label, t in times.items()}, equal


def report(name: str, calls, memory: PairMemory, repeat: int) -> None:
    timings, equal = median_us(name, calls, memory, repeat)
    sample = calls[:: max(1, len(calls) // 20)]
    ops = {label: np.median([count_numpy_operations(fn, *_arguments(name, call, memory)) for call in sample],
                            axis=0).astype(int)
           for label, fn in zip(("reference", "fused"), PARTS[name])}
    print(f"{name}: {len(calls)} calls, outputs {'equal bit for bit' if equal else 'DIFFER'}")
    for label in ("reference", "fused"):
        compute, indexing = ops[label]
        print(f"  {label:9s} {timings[label]:7.1f} µs/call  {compute + indexing:4d} numpy operations/call "
              f"({compute} ufuncs and array functions, {indexing} indexing)")
    print(f"  speed-up  {timings['reference'] / timings['fused']:.2f}x")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--method", default="game-theory")
    parser.add_argument("--penetration", type=float, default=70.0, help="CAV share [%]")
    parser.add_argument("--density", type=float, default=1800.0, help="mainline demand [veh/h]")
    parser.add_argument("--duration", type=float, default=600.0, help="collection time [s]")
    parser.add_argument("--repeat", type=int, default=10, help="calls per recorded state and function")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--network", choices=sorted(NETWORKS), default="tiny",
                        help="the tests' 1.5 km network (60 s warm-up) or the paper's (300 s warm-up)")
    args = parser.parse_args()
    recorder, memory = record_episode(args.method, args.penetration, args.density, args.seed, args.duration,
                                      args.network)
    sizes = [call[1].x.size for call in recorder.calls["role evidence"]]
    print(f"{args.method}, {args.penetration:g} % CAVs, {args.density:g} veh/h, {args.duration:g} s, "
          f"{NETWORKS[args.network]}: {len(sizes)} observer steps, {min(sizes)}-{max(sizes)} vehicles (median {int(np.median(sizes))})")
    observe = {label: float(np.median(t)) / 1e3 for label, t in recorder.observe_ns.items()}
    print(f"TrustObserver.observe in the episode: reference parts {observe['reference']:.1f} µs/call, fused "
          f"{observe['fused']:.1f} µs/call ({observe['reference'] / observe['fused']:.2f}x), outputs "
          f"{'equal bit for bit' if recorder.observe_equal else 'DIFFER'}")
    for name, calls in recorder.calls.items():
        for _ in range(3):  # warm up
            median_us(name, calls[:5], memory, 1)
        report(name, calls, memory, args.repeat)


if __name__ == "__main__":
    main()

"""Micro-benchmark: the lane-change games of one decision step, reference against the batched kernel.

Records the arguments of every `play_games` call of short real episodes (`game-theory` at 100 % CAVs
and `trust-sensitive-hv` at 70 % by default, on the tests' 1.5 km network or the paper's), then times,
on the same recorded states, both versions alternating call by call:

    play_games   lane_change_games.play_games  vs  games_kernel.play_games_fused   (find, solve, apply, count)
    solve        lane_change_games.solve_games vs  game.kernel.solve_lane_change_games_fused  (Eqs 19-23)

and the reference's stages (find, solve, apply to the egos, apply to the followers). Every output is
checked equal bit for bit (`accel`, `lateral` and the counts; the GameDecision with its Outcomes).
Prints the median µs per call over the calls that play a game (at least one ego) and over all calls,
and the numpy operations per call.

    .venv/bin/python bench/games.py
    .venv/bin/python bench/games.py --density 900 --network paper --duration 300

"numpy operations" are counted by bench/numpy_ops.py, as in bench/human_model.py and bench/trust_kernel.py:
ufunc calls (array operators included), array functions and indexing that reach numpy from Python.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import time

import numpy as np
from numpy_ops import count_numpy_operations
from trust_kernel import NETWORKS

from trustmarl_cli.control import game_theory, trust_sensitive
from trustmarl_cli.control import lane_change_games as reference
from trustmarl_cli.control.games_kernel import play_games_fused
from trustmarl_cli.game.kernel import solve_lane_change_games_fused

RUNS = (("game-theory", 100.0), ("trust-sensitive-hv", 70.0))
CONTROLLERS = (game_theory, trust_sensitive)  # the modules whose `play_games_fused` the episode calls


@dataclasses.dataclass(frozen=True)
class Call:
    """One recorded `play_games` call: its state, CAVs, parameters, the accel and lateral it started from."""

    state: object
    cav_index: np.ndarray
    params: object
    accel: np.ndarray
    lateral: np.ndarray
    trust: object
    n_egos: int


def record_episode(method: str, penetration: float, density_vph: float, seed: int, duration_s: float,
                   network: str) -> list[Call]:
    """Every `play_games` call of one episode; the trust memory is copied (it changes after the step)."""
    from trustmarl_cli.episode.loop import run_episode
    from trustmarl_cli.spec import GeometrySpec, JobSpec, ScenarioSpec

    geometry = (GeometrySpec(mainline_length_m=1500, merge_position_m=600, ramp_length_m=300) if network == "tiny"
                else GeometrySpec())
    job = JobSpec(method=method, penetration=penetration, density=density_vph, seed=seed, code_version="bench",
                  scenario=ScenarioSpec(geometry=geometry, warmup_s=60 if network == "tiny" else 300,
                                        duration_s=duration_s, max_drain_s=200))
    calls = []

    def recording(state, cav_index, params, accel, lateral, trust=None, **kwargs):
        games = reference.find_lane_change_games(state, cav_index, params.game)
        # a step without egos never reads the trust: its view is kept as is
        view = trust if trust is None or games is None else dataclasses.replace(trust,
                                                                                memory=copy.deepcopy(trust.memory))
        calls.append(Call(state, cav_index, params, accel.copy(), lateral.copy(), view,
                          0 if games is None else games.ego.size))
        return play_games_fused(state, cav_index, params, accel, lateral, trust, **kwargs)

    saved = [module.play_games_fused for module in CONTROLLERS]
    for module in CONTROLLERS:
        module.play_games_fused = recording
    try:
        run_episode(job)
    finally:
        for module, fn in zip(CONTROLLERS, saved):
            module.play_games_fused = fn
    return calls


def _play(fn, call: Call):
    accel, lateral = call.accel.copy(), call.lateral.copy()
    counts = fn(call.state, call.cav_index, call.params, accel, lateral, call.trust)
    return accel, lateral, counts


def _solve_reference(call: Call, games):
    return reference.solve_games(call.state, games, call.params, call.trust)


def _solve_fused(call: Call, games):
    """The kernel on the inputs `solve_games` hands the reference solver (as `play_games_fused` does)."""
    state, params, trust = call.state, call.params, call.trust
    partner, f = games.has_partner, np.maximum(games.follower, 0)
    partner_cav, m = partner & state.is_cav[f], games.ego.size
    tau, neutral = params.trust.tau, params.trust.initial_trust
    if trust is None:
        return solve_lane_change_games_fused(games.situation, np.ones(m), partner_cav, params=params.game.params,
                                             tau=tau, type_trust=np.full(m, float(neutral)))
    t = trust.between(np.concatenate([games.ego, f]), np.concatenate([f, games.ego]))
    return solve_lane_change_games_fused(games.situation, np.where(partner, t[:m], neutral), partner_cav,
                                         np.where(partner_cav, t[m:], np.nan), params=params.game.params, tau=tau)


def _same(got, want) -> bool:
    """Equal bit for bit (NaN where NaN), dtypes included; tuples and dataclasses field by field."""
    if isinstance(got, tuple) and not isinstance(got, np.ndarray):
        return len(got) == len(want) and all(_same(a, b) for a, b in zip(got, want))
    if dataclasses.is_dataclass(got):
        return all(_same(getattr(got, f.name), getattr(want, f.name)) for f in dataclasses.fields(got))
    if isinstance(got, np.ndarray):
        return got.dtype == want.dtype and np.array_equal(got, want, equal_nan=got.dtype.kind == "f")
    return got == want


def time_pair(calls: list[Call], pair, repeat: int) -> tuple[dict[str, list[float]], bool]:
    """µs of each call of the reference and the kernel, alternating call by call, and whether all agree."""
    times, equal = {"reference": [], "fused": []}, True
    for call in calls:
        for _ in range(repeat):
            out = {}
            for label, fn in zip(times, pair):
                start = time.perf_counter_ns()
                out[label] = fn(call)
                times[label].append((time.perf_counter_ns() - start) / 1e3)
            equal &= _same(out["fused"], out["reference"])
    return times, equal


def stage_us(calls: list[Call], repeat: int) -> dict[str, float]:
    """Median µs of the reference's stages over the calls with games."""
    stages = {"find": [], "solve": [], "apply to egos": [], "apply to followers": []}
    for call in calls:
        for _ in range(repeat):
            accel, lateral = call.accel.copy(), call.lateral.copy()
            setup = call.params.game
            t0 = time.perf_counter_ns()
            games = reference.find_lane_change_games(call.state, call.cav_index, setup)
            t1 = time.perf_counter_ns()
            decision = reference.solve_games(call.state, games, call.params, call.trust)
            t2 = time.perf_counter_ns()
            reference.apply_ego_decisions(call.state, games, decision, setup, accel, lateral)
            t3 = time.perf_counter_ns()
            reference.apply_follower_responses(call.state, games, decision, setup, accel, lateral)
            t4 = time.perf_counter_ns()
            for name, ns in zip(stages, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
                stages[name].append(ns / 1e3)
    return {name: float(np.median(t)) for name, t in stages.items()}


def count_play(fn, call: Call) -> tuple[int, int]:
    """numpy operations of one play_games call (the counter wraps the state's arrays and the trust memory)."""
    return count_numpy_operations(
        lambda state, trust, accel, lateral: fn(state, call.cav_index, call.params, accel, lateral, trust),
        call.state, call.trust, call.accel.copy(), call.lateral.copy())


def count_solve(fn, call: Call, games) -> tuple[int, int]:
    """numpy operations of one solve on a recorded step's games: the situation is wrapped with np.asarray
    already keeping the counting arrays (LaneChangeSituation's __post_init__ calls it)."""
    asarray = np.asarray
    np.asarray = np.asanyarray
    try:
        return count_numpy_operations(
            lambda state, trust, games: fn(dataclasses.replace(call, state=state, trust=trust), games),
            call.state, call.trust, games)
    finally:
        np.asarray = asarray


def unchanged_pairs(calls: list[Call]) -> tuple[int, int, int, int]:
    """(pairs, pairs whose solver inputs equal the last step's bit for bit, steps with games, steps whose every
    pair is unchanged): the pairs "skip unchanged pairs" could skip. A pair is (ego slot, partner slot); its
    inputs are the ten situation fields and T_ij, T_ji (the parameters are the episode's, fixed)."""
    last, pairs, same, steps, same_steps = {}, 0, 0, 0, 0
    for call in calls:
        games = reference.find_lane_change_games(call.state, call.cav_index, call.params.game)
        if games is None:
            last = {}
            continue
        state, sit, f = call.state, games.situation, np.maximum(games.follower, 0)
        trust = [np.zeros(f.size)] * 2 if call.trust is None else [call.trust.between(games.ego, f),
                                                                     call.trust.between(f, games.ego)]
        columns = [getattr(sit, field.name) for field in dataclasses.fields(sit)] + trust
        now = {(int(state.slot[e]), int(state.slot[p]) if p >= 0 else -1): tuple(float(c[k]) for c in columns)
               for k, (e, p) in enumerate(zip(games.ego, games.follower))}
        hits = sum(last.get(key) == row for key, row in now.items())
        pairs, same, steps, same_steps = pairs + len(now), same + hits, steps + 1, same_steps + (hits == len(now))
        last = now
    return pairs, same, steps, same_steps


def report(method: str, penetration: float, calls: list[Call], repeat: int) -> None:
    with_games = [c for c in calls if c.n_egos]
    sizes = [c.state.road.x.size for c in calls]
    egos = [c.n_egos for c in with_games]
    print(f"{method}, {penetration:g} % CAVs: {len(calls)} calls, {min(sizes)}-{max(sizes)} vehicles "
          f"(median {int(np.median(sizes))}); {len(with_games)} with games, {min(egos, default=0)}-"
          f"{max(egos, default=0)} egos (median {int(np.median(egos)) if egos else 0})")
    play = (lambda c: _play(reference.play_games, c), lambda c: _play(play_games_fused, c))
    time_pair(calls[:5], play, 1)  # warm up
    times, equal = time_pair(calls, play, repeat)
    repeated = [call for call in calls for _ in range(repeat)]  # the order time_pair ran them in
    games_only = {label: [t for t, c in zip(ts, repeated) if c.n_egos] for label, ts in times.items()}
    sample = with_games[:: max(1, len(with_games) // 20)]
    ops = {label: np.median([count_play(fn, c) for c in sample], axis=0).astype(int)
           for label, fn in (("reference", reference.play_games), ("fused", play_games_fused))}
    print(f"  play_games: outputs {'equal bit for bit' if equal else 'DIFFER'}")
    for label in times:
        compute, indexing = ops[label]
        print(f"    {label:9s} {np.median(games_only[label]):7.1f} µs/call with games, "
              f"{np.median(times[label]):6.1f} µs/call over all, {np.mean(times[label]):6.1f} µs mean; "
              f"{compute + indexing:4d} numpy operations/call with games ({compute} ufuncs and array functions, "
              f"{indexing} indexing)")
    print(f"    speed-up  {np.median(games_only['reference']) / np.median(games_only['fused']):.2f}x with games, "
          f"{np.mean(times['reference']) / np.mean(times['fused']):.2f}x in the mean")

    found = [(c, reference.find_lane_change_games(c.state, c.cav_index, c.params.game)) for c in with_games]
    solve = (lambda cg: _solve_reference(*cg), lambda cg: _solve_fused(*cg))
    solve_times, solve_equal = time_pair(found, solve, repeat)
    solve_ops = {label: np.median([count_solve(fn, c, g) for c, g in found[:: max(1, len(found) // 20)]],
                                  axis=0).astype(int)
                 for label, fn in (("reference", _solve_reference), ("fused", _solve_fused))}
    print(f"  solve (Eqs 19-23): outputs {'equal bit for bit' if solve_equal else 'DIFFER'}")
    for label in solve_times:
        compute, indexing = solve_ops[label]
        print(f"    {label:9s} {np.median(solve_times[label]):7.1f} µs/call  {compute + indexing:4d} numpy "
              f"operations/call ({compute} ufuncs and array functions, {indexing} indexing)")
    pairs, same, steps, same_steps = unchanged_pairs(calls)
    print(f"  pairs with the same inputs as at the last step: {same} of {pairs}; steps with every pair unchanged: "
          f"{same_steps} of {steps}")
    print("  reference stages (µs/call with games): "
          + ", ".join(f"{name} {us:.1f}" for name, us in stage_us(with_games, repeat).items()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--density", type=float, default=1200.0, help="mainline demand [veh/h]")
    parser.add_argument("--duration", type=float, default=300.0, help="collection time [s]")
    parser.add_argument("--repeat", type=int, default=5, help="calls per recorded state and function")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--network", choices=sorted(NETWORKS), default="tiny",
                        help="the tests' 1.5 km network (60 s warm-up) or the paper's (300 s warm-up)")
    args = parser.parse_args()
    print(f"{args.density:g} veh/h, {args.duration:g} s, {NETWORKS[args.network]}")
    for method, penetration in RUNS:
        calls = record_episode(method, penetration, args.density, args.seed, args.duration, args.network)
        report(method, penetration, calls, args.repeat)


if __name__ == "__main__":
    main()

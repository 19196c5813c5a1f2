"""The per-task bound: the best open-loop command sequence CMA-ES finds on every test condition (issue 26, item 2).

    python benchmarks/bound.py --part n2          # reference case + the 20 test conditions, both valves, n = 2
    python benchmarks/bound.py --part tradeoff    # the bound's own efficiency-against-IAE trade-off (class valve)
    python benchmarks/bound.py --part n3          # reference case + test_units3, both valves, n = 3
    python benchmarks/bound.py --part gen_n2 --evaluations 600   # the generalization draw (class valve only)
    python benchmarks/bound.py --part n2 --policies baseline:kth=table   # extra candidates (evaluate.py's specs)
    python benchmarks/bound.py --part check --of n2 --policies baseline:kth=table   # policies against the bounds
    python benchmarks/bound.py --part report      # -> bound_summary.md from the parts' JSON files

Per (valve, units, condition) one job (orv_gym/yardsticks/bound.py): the candidates (the baseline at every
k_th of 0.30..1.00 in steps of 0.01, every shipped learned policy of that valve and bundle size, and the
``--policies`` specs) rolled out on the 1 ms nominal plant under the bound's objective, then the k_th-schedule
bound (class "kth", warm-started from the best k_th schedule among them) and the valve-command bound (class
"valve", warm-started from the best valve sequence among them, the k_th bound's own commands included, so the
valve bound is at least the k_th bound). Writes, atomically, after every finished job:

* ``docs/results/yardsticks/bound_<part>.json``: per (valve, units, condition, class) the bound's return,
  IAE and efficiency, its warm start and the best candidate (returns), the check that the bound is at least
  every candidate, convergence (best at 50 / 75 / 100 % of the evaluations), restarts, evaluations and wall
  time; per job every candidate's return, IAE and efficiency and the replay differences;
* ``docs/results/yardsticks/bound_<part>_<valve>.npz``: the bound's command sequences (float64, k_th or volts
  per 1 ms step), keyed as in the JSON's ``sequence_key``.

Ray is not used: on the 2-core machine this ran on, a 2-process pool already fills the cores, and Ray's
start-up and object store cost more than they could save (``--workers``, 2 at most by default).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import REPO, load_average, machine_info, source_fingerprint, write_json  # noqa: E402

from orv_gym.atomic_files import atomic_save, atomic_write_text  # noqa: E402
from orv_gym.evaluation.conditions import Condition  # noqa: E402
from orv_gym.tasks import REFERENCE_CONDITION, TEST_MASSES_KG, TEST_RISES_DEG, UNITS3_TEST_MASSES_KG  # noqa: E402
from orv_gym.yardsticks import bound as B  # noqa: E402

OUT = REPO / "docs" / "results" / "yardsticks"
MODELS = REPO / "agents" / "models"
KTH_SWEEP = tuple(float(k) for k in np.round(np.arange(0.30, 1.0 + 1e-9, 0.01), 2))
# the trade-off's energy weights, as multiples of the env's default 1e-3 per J (x1 is the n2 part's own run)
TRADEOFF_FACTORS = (0.0, 3.0, 10.0)
TRADEOFF_CONDITIONS = ((22.0, 1.5), (27.0, 2.1), (38.0, 1.7), (44.0, 1.9))
GENERALIZATION_PARTS = ("gen_n2", "gen_n3")  # the generalization draws of n = 2 and 3 (valve class only)
# sigma0 of the valve class in volts: the return is steep in the valve command (tens of mV change the
# recruitment), so the residual starts in mV (a trial on the reference case: 6 mV improved by 33 %, 60 mV
# by nothing in 300 evaluations on the ORV; 10 mV by 38 %, 100 mV by nothing on the MVS)
VALVE_SIGMA_V = 0.006
KTH_SIGMA = 0.05  # half ranges (0.3): 0.015 in k_th
# candidates replayed in each class's env (by recorded return): a warm start comes from them. A replay in direct
# mode differs from the recorded roll-out (the kernel's map from action to volts cannot hit every float64 volt
# value; the valve's hysteresis turns a 1e-15 V difference into up to a few % of the return), so the warm start
# is the best of these replays, and the bound is checked against every candidate's recorded return.
REPLAYED = 12


@dataclass(frozen=True)
class Job:
    valve: str
    units: int
    condition: Condition
    reward_energy: float
    classes: tuple[str, ...]
    evaluations: int
    extra_policies: str
    tag: str  # the weight's key in the trade-off ("" otherwise)


def conditions_of(part: str) -> list[Condition]:
    ref = Condition(*REFERENCE_CONDITION)
    if part in GENERALIZATION_PARTS:  # the generalization draw of the tables (benchmarks/condition_sets.py)
        from orv_gym.evaluation.conditions import read_conditions_file

        return read_conditions_file(OUT / f"conditions_generalization_{part.split('_')[1]}.json")
    if part == "n3":
        return [ref] + [Condition(r, m) for r in TEST_RISES_DEG for m in UNITS3_TEST_MASSES_KG]
    if part == "tradeoff":
        return [ref] + [Condition(r, m) for r, m in TRADEOFF_CONDITIONS]
    return [ref] + [Condition(r, m) for r in TEST_RISES_DEG for m in TEST_MASSES_KG]


def shipped_policies(valve: str, units: int) -> list[Any]:
    """Every shipped learned policy (each seed) of ``valve`` with ``units`` muscles."""
    from orv_gym.evaluation.policies import parse_policies

    specs = []
    for root in sorted(MODELS.glob(f"{valve}_*")):
        if not (root / "seeds.json").is_file():
            continue
        for spec in parse_policies(str(root)):
            if spec.n_units == units and valve in spec.valves([valve]):
                specs.append(spec)
    return specs


def extra_specs(text: str, valve: str, units: int) -> list[Any]:
    from orv_gym.evaluation.policies import parse_policies

    out = []
    for spec in parse_policies(text) if text else []:
        if spec.kind in ("baseline", "table"):  # run on the bundle asked for
            spec = replace(spec, units=units)
        if valve in spec.valves([valve]) and spec.n_units == units:
            out.append(spec)
    return out


def restarts_for(valve: str, units: int, klass: str) -> tuple[B.Restart, ...]:
    lo, hi = B.command_range(valve, units, klass)
    s = KTH_SIGMA if klass == "kth" else VALVE_SIGMA_V / (0.5 * (hi - lo))
    return (B.Restart("best", s, 0.0, 0.4), B.Restart("next", s, 0.0, 0.2), B.Restart("incumbent", s / 3, 0.5, 0.4))


def _key(job: Job, klass: str) -> str:
    c = job.condition
    return f"{klass}__r{c.dtheta_deg:g}_m{c.mass_kg:g}" + (f"__{job.tag}" if job.tag else "")


def run_job(job: Job) -> dict[str, Any]:
    """Candidates, then the bound of each class, for one (valve, units, condition, energy weight)."""
    started = time.perf_counter()
    c = job.condition
    cands: list[B.Candidate] = B.baseline_sweep(job.valve, job.units, c, KTH_SWEEP, job.reward_energy)
    learned = [(s, "learned") for s in shipped_policies(job.valve, job.units)]
    learned += [(s, "extra") for s in extra_specs(job.extra_policies, job.valve, job.units)]
    for spec, source in learned:
        cands.append(B.record_policy(spec, job.valve, c, job.reward_energy, source))
    t_candidates = time.perf_counter() - started
    native = [abs(x.iae - x.native_iae) / x.native_iae for x in cands if x.native_iae]
    out: dict[str, Any] = {"valve": job.valve, "units": job.units, "dtheta_deg": c.dtheta_deg, "mass_kg": c.mass_kg,
                           "period_s": c.period_s, "reward_energy": job.reward_energy, "tag": job.tag,
                           "records": [], "sequences": {}}
    replay_diff: dict[str, dict[str, float]] = {}
    kth_bound: B.BoundResult | None = None
    for klass in job.classes:
        problem = B.BoundProblem(job.valve, job.units, c, klass, job.reward_energy)
        ev = B.SequenceEvaluator(problem)
        pool = list(cands)
        if klass == "valve" and kth_bound is not None:
            pool.append(B.record_sequence(kth_bound.problem, kth_bound.sequence, "bound:kth"))
        diffs, recorded = [], []
        # where a warm start from each of the best candidates begins: its sequence replayed in this class
        # (the others are never warm starts; see REPLAYED)
        ranked = sorted((x for x in pool if x.sequence(klass) is not None), key=lambda x: -x.episode_return)
        for cand in ranked[:REPLAYED] + [x for x in ranked[REPLAYED:] if x.source == "bound"]:
            cand.replayed[klass] = ev.episode_return(cand.sequence(klass))
            diffs.append(cand.replayed[klass] - cand.episode_return)
            recorded.append(cand.episode_return)
        d = np.abs(np.asarray(diffs))
        rel = d / np.maximum(np.abs(recorded), 1e-12)
        replay_diff[klass] = {"candidates": int(d.size), "bit_identical": int(np.sum(d == 0.0)),
                              "max_abs": float(d.max()), "max_rel": float(rel.max()),
                              "median_rel": float(np.median(rel)), "worse_than_recorded": int(np.sum(
                                  np.asarray(diffs) < 0))}
        config = B.OptimizerConfig(evaluations=job.evaluations, restarts=restarts_for(job.valve, job.units, klass))
        res = B.optimize(problem, pool, config, evaluator=ev)
        ev.close()
        if klass == "kth":
            kth_bound = res
        rp = B.replay(job.valve, job.units, c, klass, res.sequence, job.reward_energy)
        usable = [x for x in pool if x.sequence(klass) is not None]
        top = max(x.episode_return for x in usable)
        key = _key(job, klass)
        out["sequences"][key] = res.sequence
        out["records"].append({
            "valve": job.valve, "units": job.units, "dtheta_deg": c.dtheta_deg, "mass_kg": c.mass_kg,
            "period_s": c.period_s, "class": klass, "reward_energy": job.reward_energy,
            "return": res.episode_return, "iae": rp.iae, "efficiency": rp.efficiency, "status": rp.status,
            "replay_return": rp.episode_return, "replay_matches": rp.episode_return == res.episode_return,
            "warm_start": res.warm_start, "warm_start_return": res.warm_start_return,
            "best_candidate": res.best_candidate, "best_candidate_return": res.best_candidate_return,
            "gap_to_best_candidate": res.episode_return - res.best_candidate_return,
            "candidates_of_class": len(usable), "bound_at_least_every_candidate": bool(res.episode_return >= top),
            "margin_over_every_candidate": res.episode_return - top,
            "best_at": {"0.5": res.best_at(0.5), "0.75": res.best_at(0.75), "1.0": res.best_at(1.0)},
            "evaluations": res.evaluations, "restarts": res.restarts, "wall_s": res.wall_s,
            "knots": config.knots, "sequence_key": key,
        })
    out["candidates"] = {
        "baseline_kth": [x.summary() | {"kth": k} for x, k in zip(cands, KTH_SWEEP)],
        "policies": [x.summary() for x in cands[len(KTH_SWEEP):]],
    }
    out["held_rollout_vs_native_max_rel_iae"] = max(native) if native else None
    out["replay_differences"] = replay_diff
    out["candidates_wall_s"] = t_candidates
    out["wall_s"] = time.perf_counter() - started
    out["load_average_end"] = load_average()
    return out


def _worker_init() -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MKL_NUM_THREADS", "1")
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def rollout_cost(valve: str, n: int = 16) -> dict[str, Any]:
    """ms per roll-out of ``n`` perturbed valve sequences: one env stepped in Python against the batched env."""
    import gymnasium as gym

    c = Condition(*REFERENCE_CONDITION)
    problem = B.BoundProblem(valve, 2, c, "valve")
    cand = B.baseline_sweep(valve, 2, c, [0.9])[0]
    rng = np.random.default_rng(0)
    lo, hi = problem.limits
    seqs = [problem.check_sequence(np.clip(cand.valve + rng.normal(0, 0.01, cand.valve.shape), lo, hi))
            for _ in range(n)]
    ev = B.SequenceEvaluator(problem)
    ev.episode_return(seqs[0])
    t0 = time.perf_counter()
    single = [ev.episode_return(s) for s in seqs]
    t_single = time.perf_counter() - t0
    ev.close()
    venv = gym.make_vec(f"orv_gym/{'ORVArm' if valve == 'orv' else 'MVSArm'}-v1", num_envs=n, action_mode="direct",
                        dtheta_deg=c.dtheta_deg, mass_kg=c.mass_kg, vectorization_mode="vector_entry_point",
                        autoreset_mode="Disabled")
    acts = np.stack([problem.actions(s) for s in seqs], axis=1)
    t0 = time.perf_counter()
    venv.reset(seed=0, options={"dtheta_deg": c.dtheta_deg, "mass_kg": c.mass_kg})
    total = np.zeros(n)
    for a in acts:
        _o, r, _te, _tr, _i = venv.step(a)
        total += r
    t_vec = time.perf_counter() - t0
    venv.close()
    return {"population": n, "single_env_ms_per_rollout": 1e3 * t_single / n,
            "batched_env_ms_per_rollout": 1e3 * t_vec / n, "same_returns": bool(np.allclose(total, single)),
            "load_average": load_average()}


def _save_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    atomic_save(path, lambda tmp: np.savez_compressed(tmp, **arrays))


def summarize(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Overall figures per (valve, units, class, weight): mean gap to the best candidate, IAE, efficiency."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in records:
        groups.setdefault(f"{r['valve']}|n{r['units']}|{r['class']}|e{r['reward_energy']:g}", []).append(r)
    out = {}
    for k, rs in sorted(groups.items()):
        test = [r for r in rs if (r["dtheta_deg"], r["mass_kg"]) != REFERENCE_CONDITION]
        out[k] = {
            "conditions": len(rs), "test_conditions": len(test),
            "holds_everywhere": all(r["bound_at_least_every_candidate"] for r in rs),
            "mean_gap_to_best_candidate_test": float(np.mean([r["gap_to_best_candidate"] for r in test])) if test else None,
            "min_gap_to_best_candidate": float(min(r["gap_to_best_candidate"] for r in rs)),
            "mean_return_test": float(np.mean([r["return"] for r in test])) if test else None,
            "mean_best_candidate_return_test": float(np.mean([r["best_candidate_return"] for r in test])) if test else None,
            "mean_iae_test": float(np.mean([r["iae"] for r in test])) if test else None,
            "mean_efficiency_test": float(np.mean([r["efficiency"] for r in test])) if test else None,
            "evaluations": int(sum(r["evaluations"] for r in rs)), "wall_s": float(sum(r["wall_s"] for r in rs)),
        }
    return out


def check_against(of: str, policies: str, out_dir: Path) -> None:
    """Roll out ``policies`` on every condition of a finished part and compare them with its recorded bounds.

    The bound must be at least every policy; one that beats it names a condition to rerun with that policy
    among the candidates (``--part P --conditions R:M --policies ...``).
    """
    summary = json.loads((out_dir / f"bound_{of}.json").read_text())
    rows = []
    for job in summary["jobs"]:
        c = Condition(job["dtheta_deg"], job["mass_kg"], job["period_s"])
        bounds = {r["class"]: r["return"] for r in job["records"]}
        for spec in extra_specs(policies, job["valve"], job["units"]):
            cand = B.record_policy(spec, job["valve"], c, job["reward_energy"], "extra")
            for klass, r_bound in bounds.items():
                if cand.sequence(klass) is None:
                    continue
                rows.append({"policy": spec.label, "valve": job["valve"], "units": job["units"],
                             "dtheta_deg": c.dtheta_deg, "mass_kg": c.mass_kg, "reward_energy": job["reward_energy"],
                             "class": klass, "policy_return": cand.episode_return, "policy_iae": cand.iae,
                             "policy_efficiency": cand.efficiency, "bound_return": r_bound,
                             "margin": r_bound - cand.episode_return, "bound_holds": r_bound >= cand.episode_return})
    path = out_dir / f"bound_{of}_check.json"
    write_json(path, {"of": f"bound_{of}.json", "policies": policies, "rows": rows,
                      "bound_holds_everywhere": all(r["bound_holds"] for r in rows),
                      "machine": machine_info(source=source_fingerprint())})
    print(f"{sum(not r['bound_holds'] for r in rows)} of {len(rows)} rows beat the bound -> {path}")


def _f(v: Any, fmt: str = ".4g") -> str:
    return "-" if v is None else format(v, fmt)


def tradeoff_table(out_dir: Path) -> list[str]:
    """The valve bound's (IAE, efficiency) at each energy weight on the trade-off's conditions (x1: the n2 part)."""
    t_path, n_path = out_dir / "bound_tradeoff.json", out_dir / "bound_n2.json"
    if not (t_path.is_file() and n_path.is_file()):
        return []
    wanted = {(float(r), float(m)) for r, m in conditions_of_pairs("tradeoff")}
    recs = json.loads(t_path.read_text())["records"] + [
        r for r in json.loads(n_path.read_text())["records"]
        if r["class"] == "valve" and (r["dtheta_deg"], r["mass_kg"]) in wanted]
    weights = sorted({r["reward_energy"] for r in recs})
    lines = ["## The valve bound's trade-off: IAE (rad s) / efficiency at each reward_energy", "",
             "| valve | condition | " + " | ".join(f"e = {w:g}" for w in weights) + " |",
             "|---|---|" + "---|" * len(weights)]
    for v in VALVE_ORDER:
        for c in sorted(wanted):
            by_w = {r["reward_energy"]: r for r in recs if r["valve"] == v and (r["dtheta_deg"], r["mass_kg"]) == c}
            if by_w:
                cells = [f"{by_w[w]['iae']:.3g} / {_f(by_w[w]['efficiency'])}" if w in by_w else "-" for w in weights]
                lines.append(f"| {v} | {c[0]:g} / {c[1]:g} | " + " | ".join(cells) + " |")
    return lines + [""]


VALVE_ORDER = ("orv", "mvs")


def conditions_of_pairs(part: str) -> list[tuple[float, float]]:
    return [(c.dtheta_deg, c.mass_kg) for c in conditions_of(part)]


def report(out_dir: Path) -> Path:
    """``bound_summary.md``: the parts' overall figures, per-condition gaps and warm starts, the trade-off."""
    lines = ["# The per-task bound (benchmarks/bound.py)", "",
             "Generated from the bound_*.json files beside it. Return: the env's episode return at 1 ms on the "
             "nominal plant (higher is better); gap: bound return - best candidate policy's return.", ""]
    for part in ("n2", "n3", "tradeoff", *GENERALIZATION_PARTS):
        path = out_dir / f"bound_{part}.json"
        if not path.is_file():
            lines += [f"## {part}: not run", ""]
            continue
        data = json.loads(path.read_text())
        recs = data["records"]
        lines += [f"## {part}", "", f"{len(data['jobs'])} jobs, {sum(r['evaluations'] for r in recs)} evaluations, "
                  f"wall {data['wall_s']:.0f} s, load at the end {data['load_average_end']}; "
                  f"{data['evaluations_per_condition_and_class']} evaluations per condition and class.", "",
                  "| group | conditions | bound >= every candidate | mean gap (test) | mean bound return (test) | "
                  "mean best candidate (test) | mean IAE (test) | mean efficiency (test) |",
                  "|---|---|---|---|---|---|---|---|"]
        for k, g in data["summary"].items():
            lines.append(f"| {k} | {g['conditions']} | {g['holds_everywhere']} | {_f(g['mean_gap_to_best_candidate_test'])} "
                         f"| {_f(g['mean_return_test'])} | {_f(g['mean_best_candidate_return_test'])} | "
                         f"{_f(g['mean_iae_test'])} | {_f(g['mean_efficiency_test'])} |")
        lines += ["", "| valve | n | condition | e | class | best candidate | its return | warm start | warm start's "
                  "replay | bound | gap | at 50 % | at 75 % | IAE | efficiency | holds |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in sorted(recs, key=lambda r: (r["valve"], r["reward_energy"], r["class"], r["dtheta_deg"], r["mass_kg"])):
            lines.append(
                f"| {r['valve']} | {r['units']} | {r['dtheta_deg']:g} / {r['mass_kg']:g} | {r['reward_energy']:g} | "
                f"{r['class']} | {r['best_candidate']} | {r['best_candidate_return']:.5g} | {r['warm_start']} | "
                f"{r['warm_start_return']:.5g} | {r['return']:.5g} | {r['gap_to_best_candidate']:.3g} | "
                f"{r['best_at']['0.5']:.5g} | {r['best_at']['0.75']:.5g} | {r['iae']:.4g} | {_f(r['efficiency'])} | "
                f"{r['bound_at_least_every_candidate']} |")
        lines.append("")
    lines += tradeoff_table(out_dir)
    path = out_dir / "bound_summary.md"
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--part", choices=("n2", "tradeoff", "n3", *GENERALIZATION_PARTS, "check", "report"),
                    required=True)
    ap.add_argument("--of", default="n2", help="--part check: the finished part whose bounds to check")
    ap.add_argument("--valves", default="orv,mvs")
    ap.add_argument("--evaluations", type=int, default=1200, help="roll-outs per (condition, class)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--policies", default="", help="extra candidate policies, evaluate.py's --policies syntax")
    ap.add_argument("--conditions", default="", help="only these 'rise:mass' conditions (comma list)")
    ap.add_argument("--out", default=str(OUT))
    ap.add_argument("--resume", action="store_true", help="keep the jobs already in the part's JSON")
    ap.add_argument("--rerun", default="",
                    help="with --resume: drop these 'rise:mass' jobs (of --valves) from the part's JSON and run them "
                         "again (a policy beat the bound there: bound_<part>_check.json); recorded under 'reruns'")
    ap.add_argument("--reason", default="", help="with --rerun: why, recorded beside it")
    args = ap.parse_args(argv)
    out_dir = Path(args.out)
    if args.part == "check":
        check_against(args.of, args.policies, out_dir)
        return
    if args.part == "report":
        print(f"-> {report(out_dir)}")
        return
    valves = [v.strip() for v in args.valves.split(",") if v.strip()]
    for v in valves:
        B.check_valve(v)
    units = 3 if args.part in ("n3", "gen_n3") else 2
    conditions = conditions_of(args.part)
    if args.conditions:
        wanted = {tuple(float(x) for x in t.split(":")) for t in args.conditions.split(",")}
        conditions = [c for c in conditions if (c.dtheta_deg, c.mass_kg) in wanted]
    if args.part == "tradeoff":
        weights = [(f * B.DEFAULT_REWARD_ENERGY, f"e{f:g}x") for f in TRADEOFF_FACTORS]
        classes: tuple[str, ...] = ("valve",)
    elif args.part in GENERALIZATION_PARTS:  # the valve-command bound only: the one every controller is scored on
        weights = [(B.DEFAULT_REWARD_ENERGY, "")]
        classes = ("valve",)
    else:
        weights = [(B.DEFAULT_REWARD_ENERGY, "")]
        classes = B.CLASSES
    jobs = [Job(v, units, c, w, classes, args.evaluations, args.policies, tag)
            for w, tag in weights for c in conditions for v in valves]
    json_path = out_dir / f"bound_{args.part}.json"
    done: list[dict[str, Any]] = []
    arrays: dict[str, dict[str, np.ndarray]] = {v: {} for v in valves}
    previous: dict[str, Any] = {}
    if args.rerun and not args.resume:
        ap.error("--rerun goes with --resume (it keeps every other job of the part)")
    if args.resume and json_path.is_file():
        previous = json.loads(json_path.read_text())
        done = previous["jobs"]
        if args.rerun:
            again = {tuple(float(x) for x in t.split(":")) for t in args.rerun.split(",")}
            done = [d for d in done if not (d["valve"] in valves and (d["dtheta_deg"], d["mass_kg"]) in again)]
            conditions_again = [c for c in conditions if (c.dtheta_deg, c.mass_kg) in again]
            jobs = [Job(v, units, c, w, classes, args.evaluations, args.policies, tag)
                    for w, tag in weights for c in conditions_again for v in valves]
        for v in valves:
            npz = out_dir / f"bound_{args.part}_{v}.npz"
            if npz.is_file():
                arrays[v] = dict(np.load(npz))
        seen = {(d["valve"], d["dtheta_deg"], d["mass_kg"], d["tag"]) for d in done}
        jobs = [j for j in jobs if (j.valve, j.condition.dtheta_deg, j.condition.mass_kg, j.tag) not in seen]
    meta = {
        "what": "the best open-loop command sequence found per task (issue 26, item 2); orv_gym/yardsticks/bound.py",
        "objective": "the env's episode return at agent_dt = control_dt = 1 ms on the nominal plant: "
                     "-(100 x IAE + reward_energy x E_supply) - failure; reward_energy as given per record",
        "classes": {"kth": "k_th schedule, one threshold per 1 ms step (threshold mode)",
                    "valve": "valve command(s) in volts, one per spool per 1 ms step (direct mode)"},
        "parameterization": f"warm start + {B.DEFAULT_KNOTS}-knot piecewise-linear residual per channel, clipped "
                            "to the command range; restarts: the best candidate, the next distinct one, then the "
                            "incumbent with the knots moved by half a spacing",
        "optimizer": "CMA-ES (cma " + __import__("cma").__version__ + "), sigma0 " + f"{KTH_SIGMA} half ranges "
                     f"(k_th), {VALVE_SIGMA_V * 1e3:g} mV (valve); the incumbent restart a third of that",
        "kth_sweep": [KTH_SWEEP[0], KTH_SWEEP[-1], 0.01],
        "evaluations_per_condition_and_class": args.evaluations,
        "workers": args.workers, "extra_policies": args.policies,
        "machine": machine_info(source=source_fingerprint()),
        "note": "wall times on a shared 2-core machine (other jobs running): see the load averages",
    }
    if args.part == "n2" and not args.resume:
        meta["rollout_cost"] = {v: rollout_cost(v) for v in valves}
        print("rollout cost:", json.dumps(meta["rollout_cost"]), flush=True)
    for key in ("rollout_cost", "wall_s_note", "reruns"):  # a resumed part keeps what its first run recorded
        if key in previous and key not in meta:
            meta[key] = previous[key]
    if previous:  # wall_s is this run's: the first run's is kept beside it (set by hand where a note says it)
        meta["wall_s_first_run"] = previous.get("wall_s_first_run", previous.get("wall_s"))
    if previous and previous.get("extra_policies") != args.policies:
        meta["extra_policies"] = f"{previous.get('extra_policies')}; resumed with: {args.policies or 'none'}"
    if args.rerun:
        meta["reruns"] = [*meta.get("reruns", []), {
            "valves": valves, "conditions": args.rerun, "reason": args.reason, "evaluations": args.evaluations,
            "extra_policies": args.policies, "machine": meta["machine"]}]
    started = time.perf_counter()

    def write() -> None:
        records = [r for d in done for r in d["records"]]
        slim = [{k: v for k, v in d.items() if k != "sequences"} for d in done]
        write_json(json_path, {**meta, "summary": summarize(records), "records": records, "jobs": slim,
                               "wall_s": time.perf_counter() - started, "load_average_end": load_average()})
        for v in valves:
            if arrays[v]:
                _save_npz(out_dir / f"bound_{args.part}_{v}.npz", arrays[v])

    def collect(result: dict[str, Any]) -> None:
        arrays[result["valve"]].update(result["sequences"])
        done.append(result)
        for r in result["records"]:
            print(f"{r['valve']} n={r['units']} {r['dtheta_deg']:g}/{r['mass_kg']:g} e={r['reward_energy']:g} "
                  f"{r['class']}: {r['return']:.6g} (best candidate {r['best_candidate']} "
                  f"{r['best_candidate_return']:.6g}, gap {r['gap_to_best_candidate']:.3g}, holds "
                  f"{r['bound_at_least_every_candidate']}) {r['wall_s']:.0f} s", flush=True)
        write()

    if args.workers <= 1:
        for j in jobs:
            collect(run_job(j))
    else:
        ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
        with ProcessPoolExecutor(max_workers=min(args.workers, 2, max(1, len(jobs))), mp_context=ctx,
                                 initializer=_worker_init) as pool:
            pending = {pool.submit(run_job, j) for j in jobs}
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    collect(fut.result())
    write()
    print(f"-> {json_path} ({time.perf_counter() - started:.0f} s)")


if __name__ == "__main__":
    main()

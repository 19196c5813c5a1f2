"""Score trained run folders on the validation draw of tasks, against the per-task table: the recipe diagnosis.

The learned-control recipe is chosen here, never on the test grid or the generalization draw: each run
folder's final model (``model.zip``, what the results score) is rolled out once on every task of the
validation draw that chose the table's scheme (48 (rise, mass) pairs drawn with seed 2601; ``sets.validation`` of
``docs/results/yardsticks/kth_table_<valve>_n<units>.json``), and its return under the benchmark's
objective (the default env's weights, ``orv_gym.yardsticks.normalized.row_return``) is set beside the
table's on the same task.

    python benchmarks/learned_validation.py runs/diag/orv_rt_norm runs/diag/orv_rt_abs \\
        --out docs/results/learned/diagnosis/validation_orv.json

Writes one JSON: per run, the mean return, the table's, the tasks it is worse / better on, the worst ratio of
objectives (run / table) and every task's returns.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from orv_gym.atomic_files import atomic_write_text
from orv_gym.evaluation.actors import make_actor, make_env
from orv_gym.evaluation.conditions import Condition
from orv_gym.evaluation.model_loading import final_model, learned_spec
from orv_gym.evaluation.policy_spec import evaluation_env_kwargs
from orv_gym.evaluation.rollout import episode_metrics, rollout
from orv_gym.yardsticks.normalized import row_return
from orv_gym.yardsticks.table import shipped_table_path

SEED = 0  # the evaluation's episode seed (evaluate.py --seed default)


def validation_set(valve: str, units: int) -> tuple[list[tuple[float, float]], list[float]]:
    """The validation draw's tasks and the table's return on each (from the shipped table's report)."""
    report = json.loads(shipped_table_path(valve, units).with_suffix(".json").read_text())
    sets = report["sets"]["validation"]
    return [tuple(c) for c in sets["conditions"]], list(sets["table"]["per_condition_return"])


def score_run(folder: Path) -> dict:
    spec = learned_spec(final_model(folder))  # the final model, as the results score (no selection)
    env_id = spec.env_id
    valve = "mvs" if "MVS" in env_id else "orv"
    units = int(spec.env_kwargs.get("units", 2))
    tasks, table_returns = validation_set(valve, units)
    conditions = [Condition(dtheta_deg=r, mass_kg=m) for r, m in tasks]
    env_id, kwargs = evaluation_env_kwargs(spec, valve, False, {})
    env = make_env(env_id, kwargs, conditions)
    act = make_actor(spec, env)
    started = time.perf_counter()
    rows = [episode_metrics(rollout(env, act, c, SEED)) for c in conditions]
    returns = [row_return(m) for m in rows]
    env.close()
    ours, table = np.array(returns), np.array(table_returns)
    ratio = ours / table  # both negative: the ratio of objectives
    curve = learning_curve(folder)
    return {
        "learning_curve": curve,
        "run": str(folder), "model": spec.model_path, "valve": valve, "units": units, "label": spec.label,
        "mean_return": float(ours.mean()), "table_mean_return": float(table.mean()),
        "gain_over_table": float(ours.mean() - table.mean()),
        "worse_than_table": int(np.sum(ours < table - 1e-12)), "better_than_table": int(np.sum(ours > table + 1e-12)),
        "worst_objective_ratio": float(ratio.max()), "tasks": len(tasks), "wall_s": round(time.perf_counter() - started, 1),
        "per_task": [{"dtheta_deg": r, "mass_kg": m, "return": float(a), "table_return": float(b),
                      "iae": row["iae"], "energy_supply_j": row["energy_supply_j"], "status": row["status"]}
                     for (r, m), a, b, row in zip(tasks, ours, table, rows)],
    }


def learning_curve(folder: Path) -> dict | None:
    """The training's periodic evaluations (SB3's ``eval/evaluations.npz``: the env's reward on the training
    config's own validation conditions): steps, mean return, and the step of the best."""
    path = folder / "eval" / "evaluations.npz"
    if not path.is_file():
        return None
    data = np.load(path)
    means = data["results"].mean(axis=1)
    return {"timesteps": data["timesteps"].tolist(), "mean_return": [float(m) for m in means],
            "best_at": int(data["timesteps"][int(np.argmax(means))])}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="run folders (train.py --out, one seed each)")
    parser.add_argument("--out", type=Path, required=True, help="JSON file to write")
    args = parser.parse_args(argv)
    missing = [str(p) for p in args.runs if not p.is_dir()]
    if missing:
        parser.error(f"no such run folder: {', '.join(missing)}")
    results = [score_run(p) for p in args.runs]
    for r in results:
        print(f"{r['run']}: mean return {r['mean_return']:.4f} (table {r['table_mean_return']:.4f}), "
              f"worse on {r['worse_than_table']}/{r['tasks']}, worst ratio {r['worst_objective_ratio']:.2f}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    command = "python benchmarks/learned_validation.py " + " ".join(sys.argv[1:] if argv is None else argv)
    atomic_write_text(args.out, json.dumps({"command": command, "seed": SEED, "runs": results}, indent=1) + "\n")
    atomic_write_text(args.out.with_suffix(".md"), markdown(results, args.out.name))
    return 0


def markdown(results: list[dict], source: str) -> str:
    """The runs against the table on the validation draw, one row each (generated beside the JSON)."""
    from orv_gym.evaluation.formatting import markdown_table

    rows = [(f"`{r['run']}`",
             f"{r['mean_return']:.4f}", f"{r['table_mean_return']:.4f}", f"{r['gain_over_table']:+.4f}",
             f"{r['worse_than_table']}/{r['tasks']}", f"{r['worst_objective_ratio']:.2f}",
             "-" if not r["learning_curve"] else f"{r['learning_curve']['best_at']} of "
             f"{r['learning_curve']['timesteps'][-1]}") for r in results]
    table = markdown_table(["run", "mean return", "table's", "gain", "tasks worse than the table",
                            "worst objective ratio to the table",
                            "training's periodic evaluation: best at step, of"], rows)
    return (f"Generated by `benchmarks/learned_validation.py` (`{source}`): each run's final model on the "
            f"validation draw ({results[0]['tasks']} tasks), the benchmark's objective.\n\n{table}\n")


if __name__ == "__main__":
    raise SystemExit(main())

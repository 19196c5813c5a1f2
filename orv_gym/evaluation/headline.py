"""The README's headline: its figures, results table and prose, made from the result files and the shipped models.

``python -m orv_gym.evaluation.headline`` (from a checkout) reads the
learned-control evaluation (``docs/results/learned``: ``over_seeds.json``,
``results.csv``) and the shipped models (``agents/models``) and writes

* ``docs/figures/headline_reference.png``: the reference case on both valves,
  the reference baseline of each valve against the median seed of its learned
  ``k_th`` schedule (rolled out here, through the same roll-out as
  ``evaluate.py``);
* ``docs/figures/headline_tradeoff.png``: mean IAE against mean efficiency on
  the evaluation's conditions, for the baseline at every ``k_th`` the
  evaluation holds and for every seed of every learned group;
* the README's results table (between its ``headline-results`` markers), the
  table :func:`results_table` makes from ``over_seeds.json``, which the
  documentation's learned-control page shows too;
* the README's prose under it (between its ``headline-prose`` markers), its
  figures read from ``over_seeds.json`` and ``frontier.json`` of the
  evaluation and of its bundles of three (``units3/``), its claims checked
  against them (:mod:`.headline_prose`).

``--table-only`` rewrites the README's table and prose and leaves the figures
(no roll-outs); ``--check`` writes nothing and exits 1 if the README's table
or prose is not the one the result files give (the tests check the same).
Rerun this after ``agents/evaluate_learned.sh`` has rewritten the results.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..atomic_files import atomic_write_text
from ..text import fmt
from .conditions import Condition, EvaluationError, make_grid
from .formatting import iqm_ci_text, markdown_table
from .headline_prose import PROSE_END, PROSE_START, ProseSources, readme_prose

README_START = "<!-- headline-results:start (python -m orv_gym.evaluation.headline) -->"
README_END = "<!-- headline-results:end -->"
# the groups whose median seeds the reference-case figure shows, one per valve
FIGURE_GROUPS = ("orv_threshold", "mvs_threshold")
# the groups of the README's results table: the best learned policies (the residual on the per-task table) and
# the policies the shipped defaults train (the learned k_th schedules)
README_GROUPS = ("orv_residual_table", "mvs_residual_table", *FIGURE_GROUPS)

# a seeds root's name -> what the policy is (its valve is a column of its own)
_KINDS = (
    ("threshold", "learned `k_th` schedule (threshold mode)"),
    ("residual", "residual on the baseline"),
    ("direct", "direct (no baseline)"),
)
_VARIANTS = (("_table", "on the per-task table's `k_th`"),
             ("_robust", "trained on randomized plants"), ("_1m", "1 000 000 training steps"),
             ("_units3", "bundle of three muscles"), ("_absolute", "absolute tracking reward"),
             ("_normalized", "per-task normalized tracking reward"))


def policy_name(group: str) -> str:
    """A seeds root's name in words: ``mvs_threshold_1m`` -> ``learned `k_th` schedule (threshold mode), ...``."""
    name = next((words for key, words in _KINDS if f"_{key}" in group), group)
    extras = [words for key, words in _VARIANTS if group.endswith(key) or f"{key}_" in group]
    return ", ".join([name, *extras])


def trained_env_ids(over_seeds: Mapping[str, Any], models: Path) -> dict[str, str]:
    """Each group's training env id, from its seeds root's ``seeds.json`` under ``models`` (if it has one)."""
    out = {}
    for g in over_seeds["groups"]:
        manifest = models / g["group"] / "seeds.json"
        if manifest.is_file():
            env = json.loads(manifest.read_text()).get("train_args", {}).get("env")
            if env:
                out[g["group"]] = str(env)
    return out


def results_table(over_seeds: Mapping[str, Any], exclude: Sequence[str] = (),
                  env_ids: Mapping[str, str] | None = None, include: Sequence[str] | None = None) -> str:
    """The learned-control results as one Markdown table, one row per seeds root in ``over_seeds.json``.

    IAE over the reference baseline's (the valve's best fixed ``k_th``, the
    ``reference`` of each group), efficiency minus the reference's, both as the
    IQM over the seeds with its 95 % bootstrap CI; the worst condition for the
    median over the seeds and for the worst seed. When the evaluation measured
    the baseline's frontier (``evaluate.py --frontier``: a ``frontier`` entry
    per group), the table leads with that yardstick (IAE at matched efficiency,
    efficiency at matched IAE, the seeds a baseline point dominates) and its
    worst conditions are against the matched baseline. Groups whose name
    contains one of ``exclude`` are left out, and with ``include`` only the groups it names are kept.
    ``env_ids`` (group -> the env id it was trained on, :func:`trained_env_ids`) adds the env column.
    """
    env_ids = dict(env_ids or {})
    frontier = any("frontier" in g for g in over_seeds["groups"])
    header = ["policy (PPO)", "env" if env_ids else "valve", "seeds"]
    if frontier:
        header += ["IAE / frontier at matched efficiency: IQM [95 % CI]",
                   "efficiency - frontier at matched IAE: IQM [95 % CI]", "dominated seeds"]
    header += ["reference", "IAE / reference: IQM [95 % CI]", "efficiency - reference: IQM [95 % CI]",
               "worst condition: median seed / worst seed" + (" (vs matched baseline)" if frontier else ""),
               "failures"]
    if frontier:
        header.append("worst condition of each seed (seed: ratio)")
    yardsticks = over_seeds.get("yardsticks") or {}
    if yardsticks:
        header += ["gap to the bound closed from the per-task table: IQM [95 % CI]", "P(seed > table) [95 % CI]"]
    body = []
    for g in over_seeds["groups"]:
        if any(part in g["group"] for part in exclude) or (include is not None and g["group"] not in include):
            continue
        reference = str(g["reference"]).replace("baseline:kth=", "baseline, `k_th` = ")
        env = f"`{env_ids[g['group']].removeprefix('orv_gym/')}`" if g["group"] in env_ids else g["valve"].upper()
        cells = [policy_name(g["group"]), env, str(len(g["seeds"]))]
        f = g.get("frontier")
        if frontier:
            cells += ["n/a", "n/a", "n/a"] if f is None else [
                iqm_ci_text(f, "iae_ratio_matched_efficiency", ".3f"),
                iqm_ci_text(f, "efficiency_gain_matched_iae", "+.4f"),
                f"{len(f['dominated_seeds'])} / {len(g['seeds'])}",
            ]
        worst = (g["worst_condition_ratio"], g["worst_seed_condition_ratio"]) if not (frontier and f) else (
            f["worst_matched_condition_ratio"], f["worst_seed_matched_condition_ratio"])
        cells += [
            reference,
            iqm_ci_text(g, "iae_ratio", ".3f"), iqm_ci_text(g, "efficiency_diff", "+.4f"),
            f"{fmt(worst[0], '.2f')} x / {fmt(worst[1], '.2f')} x",
            str(g["failures"]),
        ]
        if frontier:
            per_seed = (f or {}).get("worst_matched_condition_ratio_per_seed") or {}
            cells.append(", ".join(f"{seed}: {fmt(ratio, '.2f')}" for seed, ratio in
                                   sorted(per_seed.items(), key=lambda item: int(item[0]))) or "n/a")
        if yardsticks:
            cells += _table_scores(yardsticks.get(g["valve"], {}), Path(g["group"]).name)
        body.append(cells)
    return markdown_table(header, body)


def _table_scores(entry: Mapping[str, Any], group: str) -> list[str]:
    """(the IQM of the gap closed from the table, P(group > table)) of a group, from over_seeds' ``yardsticks``."""
    ref = (entry.get("references") or {}).get("table") or {}
    g = (ref.get("groups") or {}).get(group)
    p = (ref.get("probability_of_improvement") or {}).get(f"{group} > table")
    if g is None or p is None:
        return ["n/a", "n/a"]
    iq = g["iqm"]
    return [f"{iq['point']:.3f} [{iq['ci'][0]:.3f}, {iq['ci'][1]:.3f}]",
            f"{p['point']:.2f} [{p['ci'][0]:.2f}, {p['ci'][1]:.2f}]"]


def readme_block(over_seeds: Mapping[str, Any], models: Path) -> str:
    """The README's generated results block, markers included: the shipped default policies (``README_GROUPS``,
    5 seeds each); the other variants (residual, direct, randomized plants, recipe trials) are on the docs."""
    table = results_table(over_seeds, include=README_GROUPS, env_ids=trained_env_ids(over_seeds, models))
    return "\n".join([README_START, table, README_END])


def _replace_block(text: str, first: str, last: str, block: str, what: str) -> str:
    start, end = text.find(first), text.find(last)
    if start < 0 or end < start:
        raise EvaluationError(f"the README has no {what} ({first} ... {last})")
    return text[:start] + block + text[end + len(last):]


def replace_readme_block(readme: str, block: str) -> str:
    """``readme`` with its headline-results block replaced by ``block``; EvaluationError if it has none."""
    return _replace_block(readme, README_START, README_END, block, "results block")


def generated_readme(readme: str, results: Path, models: Path, units3: Path) -> str:
    """``readme`` with its results table and, if it has the ``headline-prose`` markers, its prose regenerated
    from the evaluation folders ``results`` (two muscles) and ``units3`` (three)."""
    text = replace_readme_block(readme, readme_block(read_over_seeds(results / "over_seeds.json"), models))
    if PROSE_START in text:
        prose = readme_prose(ProseSources.read(results, units3))
        text = _replace_block(text, PROSE_START, PROSE_END, prose, "prose block")
    return text


def read_result_rows(path: Path) -> list[dict[str, Any]]:
    """The rows of an evaluation's ``results.csv``: numbers as floats, empty cells as None, text as text."""
    if not path.is_file():
        raise EvaluationError(f"no evaluation results at {str(path)!r} (written by evaluate.py --out)")
    text_columns = {"policy", "kind", "valve", "controller", "action_mode", "experiment", "status", "source",
                    "recruit_angles_deg"}
    rows = []
    with path.open(newline="") as handle:
        for r in csv.DictReader(handle):
            rows.append({key: value if key in text_columns else (float(value) if value else None)
                         for key, value in r.items()})
    return rows


def read_over_seeds(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise EvaluationError(f"no over-seeds statistics at {str(path)!r} (written by evaluate.py with seeds roots)")
    data = json.loads(path.read_text())
    if "groups" not in data:
        raise EvaluationError(f"{str(path)!r} has no 'groups': not an over_seeds.json")
    return data


def reference_trajectories(over_seeds: Mapping[str, Any], models: Path,
                           groups: Sequence[str] = FIGURE_GROUPS) -> list[dict[str, Any]]:
    """The reference case rolled out for each group's reference baseline and median seed (both on its env version)."""
    from dataclasses import replace

    from .jobs import Job, run_job
    from .spec_parsing import parse_policy

    condition: Condition = make_grid("reference")[0]
    by_name = {g["group"]: g for g in over_seeds["groups"]}
    trajectories: list[dict[str, Any]] = []
    for name in groups:
        if name not in by_name:
            raise EvaluationError(f"over_seeds.json has no group {name!r}; it has {sorted(by_name)}")
        group = by_name[name]
        learned = parse_policy(str(models / group["median_seed_policy"] / "model.zip"))
        learned = replace(learned, label=f"learned k_th schedule (seed {group['median_seed']})")
        baseline = parse_policy(str(group["reference"]))
        baseline = replace(baseline, version=learned.env_version)
        for spec in (baseline, learned):
            job = Job(spec, group["valve"], (condition,), trajectories_for=(condition,))
            trajectories += run_job(job).trajectories
    return trajectories


def write_headline(results: Path, models: Path, figures: Path | None, readme: Path | None,
                   units3: Path | None = None) -> list[Path]:
    """Both figures (unless ``figures`` is None) and the README's table and prose (atomic writes; ``units3``: the
    bundles of three's evaluation, default ``results/units3``); returns the paths written."""
    from ..plotting import plot_headline_reference, plot_tradeoff

    over_seeds = read_over_seeds(results / "over_seeds.json")
    written = []
    if figures is not None:
        rows = read_result_rows(results / "results.csv")
        written += [figures / "headline_reference.png", figures / "headline_tradeoff.png"]
        plot_headline_reference(reference_trajectories(over_seeds, models), written[0])
        plot_tradeoff(rows, over_seeds, written[1])
    if readme is not None:
        atomic_write_text(readme, generated_readme(readme.read_text(), results, models, units3 or results / "units3"))
        written.append(readme)
    return written


def check_readme(readme: Path, results: Path, models: Path, units3: Path) -> int:
    """``--check``: 0 if the README's table and prose are the ones the result files give, else 1 (and why)."""
    text = readme.read_text()
    if readme_block(read_over_seeds(results / "over_seeds.json"), models) not in text:
        print(f"{readme}: the results table is not the one {results / 'over_seeds.json'} gives; "
              "rerun python -m orv_gym.evaluation.headline", file=sys.stderr)
        return 1
    if PROSE_START in text and readme_prose(ProseSources.read(results, units3)) not in text:
        print(f"{readme}: the prose under the results table is not the one {results} and {units3} give; "
              "rerun python -m orv_gym.evaluation.headline --table-only", file=sys.stderr)
        return 1
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m orv_gym.evaluation.headline",
        description="The README's headline figures, results table and the prose under it, from the "
                    "learned-control results and the shipped models.",
    )
    parser.add_argument("--results", type=Path, default=Path("docs/results/learned"),
                        help="the learned-control evaluation's folder (over_seeds.json, results.csv)")
    parser.add_argument("--models", type=Path, default=Path("agents/models"),
                        help="the folder the seeds roots of over_seeds.json are in")
    parser.add_argument("--figures", type=Path, default=Path("docs/figures"), help="where the figures go")
    parser.add_argument("--units3", type=Path, default=None,
                        help="the bundles of three's evaluation folder (over_seeds.json, frontier.json) the README's "
                             "prose reads (default: RESULTS/units3)")
    parser.add_argument("--readme", type=Path, default=Path("README.md"),
                        help="the README whose table and prose are replaced")
    parser.add_argument("--table-only", action="store_true",
                        help="rewrite the README's table and prose only (no roll-outs, the figures stay as they are)")
    parser.add_argument("--check", action="store_true",
                        help="write nothing; exit 1 if the README's table or prose differs from the result files'")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        units3 = args.units3 or args.results / "units3"
        if args.check:
            return check_readme(args.readme, args.results, args.models, units3)
        figures = None if args.table_only else args.figures
        for path in write_headline(args.results, args.models, figures, args.readme, units3):
            print(f"wrote {path}")
    except (EvaluationError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

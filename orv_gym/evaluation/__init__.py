"""Evaluation of policies (the study's baseline and trained SB3 models) over the condition grid.

Every policy - the baseline controller and any trained model - is scored by
the same roll-out through the Gymnasium environments and the same metric
code; ``evaluate.py`` / ``orv-evaluate`` (:mod:`orv_gym.cli.evaluate`) is the
command line on top. Modules, lowest first:

* :mod:`.conditions` - the task conditions and named grids, :class:`EvaluationError`
* :mod:`.formatting`, :mod:`.row_values` - Markdown tables and ``IQM [CI]`` cells; the condition key of a row
* :mod:`.policy_spec` - :class:`PolicySpec`, the baseline's spec
* :mod:`.model_loading` - run folders (ours, the RL Zoo's) read into specs, the models loaded
* :mod:`.spec_parsing` - the command line's policy specs (:mod:`.policies` re-exports the four)
* :mod:`.actors` - the envs and actors (obs -> action)
* :mod:`.rollout` - one episode and its metrics
* :mod:`.jobs` - (policy, valve, conditions) jobs on a process pool
* :mod:`.frontier` - the baseline's ``k_th`` frontier, matched-efficiency ratios, dominance
* :mod:`.over_seeds` - learned policies' statistics over seeds (against a reference and the frontier)
* :mod:`.tables` - Markdown and CSV text of the rows
* :mod:`.study` / :mod:`.discussion` - the study's parametric studies, docs/reproduction.md

Figures are in :mod:`orv_gym.plotting`, the row helpers both use in
:mod:`orv_gym.result_rows`. Nothing here writes a file except
:func:`~.study.write_study`, atomically (:mod:`orv_gym.atomic_files`).
"""

from .. import VALVES
from ..result_rows import CSV_COLUMNS
from ..tasks import GRIDS, REFERENCE_CONDITION
from .conditions import Condition, EvaluationError, make_grid, read_conditions_file, trajectory_condition
from .frontier import Frontier, FrontierError, FrontierPoint, frontier_rows, valve_frontiers
from .jobs import Job, JobResult, make_jobs, run_job, run_jobs
from .over_seeds import frontier_seed_table, group_of, seed_groups, seed_table
from .policies import (  # the re-exporting module: orv_gym.evaluation.policies.* is used as such (sweeps)
    MAX_UNITS,
    PolicySpec,
    baseline_spec,
    check_policy,
    env_version_of,
    evaluation_env_kwargs,
    make_actor,
    make_env,
    parse_policies,
    parse_policy,
    split_policy_list,
    unique_labels,
    units_of,
)
from .rollout import Episode, average_metrics, episode_metrics, rollout
from .row_values import row_conditions_float
from .study import run_bench, study_report, write_study
from .tables import (
    averaged,
    averaged_table,
    csv_text,
    experiment_section,
    faults_section,
    kth_table,
    per_condition_table,
    reference_of,
    summary_markdown,
)

__all__ = [
    "CSV_COLUMNS", "MAX_UNITS", "Condition", "Episode", "EvaluationError", "Frontier", "FrontierError",
    "FrontierPoint", "GRIDS", "Job", "JobResult", "PolicySpec", "frontier_rows", "frontier_seed_table",
    "row_conditions_float", "units_of", "valve_frontiers",
    "REFERENCE_CONDITION", "VALVES", "average_metrics", "averaged", "averaged_table", "baseline_spec", "env_version_of",
    "check_policy", "csv_text", "episode_metrics", "experiment_section", "evaluation_env_kwargs", "faults_section",
    "group_of",
    "kth_table", "make_actor", "make_env", "make_grid", "make_jobs", "parse_policies", "parse_policy",
    "per_condition_table", "read_conditions_file", "reference_of", "rollout", "run_bench", "run_job", "run_jobs",
    "seed_groups",
    "seed_table", "split_policy_list", "study_report", "summary_markdown", "trajectory_condition", "unique_labels",
    "write_study",
]

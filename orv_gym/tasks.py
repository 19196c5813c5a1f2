"""The tracking task and the study's condition grids: what the arm is asked to do.

:class:`ArmTask` is one half-cosine rise (rise, tip mass, period, final
angle, hold); the simulation runner, the environments, the baseline policy
and the evaluation all build their tasks from it. The grids of the study
(rises x tip masses, the k_th and Q_N sweeps) and the few conditions the
training's periodic evaluation uses live here too, so every layer draws
them from one place.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .params import ParameterError, SystemParams, apply_overrides
from .reference import half_cosine


@dataclass(frozen=True)
class ArmTask:
    """A half-cosine rise of ``rise_deg`` in ``period_s`` ending at ``final_angle_deg``."""

    rise_deg: float = 20.0
    tip_mass_kg: float = 2.2
    period_s: float = 0.5
    final_angle_deg: float = 0.0
    hold_s: float = 0.0

    def validate(self) -> ArmTask:
        for name in ("rise_deg", "tip_mass_kg", "period_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ParameterError(f"ArmTask.{name} must be a finite number > 0, got {value!r}")
        if not (math.isfinite(self.hold_s) and self.hold_s >= 0):
            raise ParameterError(f"ArmTask.hold_s must be >= 0, got {self.hold_s!r}")
        if not math.isfinite(self.final_angle_deg):
            raise ParameterError(f"ArmTask.final_angle_deg must be finite, got {self.final_angle_deg!r}")
        return self

    @property
    def initial_angle_rad(self) -> float:
        return math.radians(self.final_angle_deg - self.rise_deg)

    @property
    def rise_rad(self) -> float:
        return math.radians(self.rise_deg)

    @property
    def duration_s(self) -> float:
        return self.period_s + self.hold_s

    def reference(self, t: float) -> tuple[float, float, float]:
        return half_cosine(t, self.initial_angle_rad, self.rise_rad, self.period_s)

    def apply(self, params: SystemParams) -> SystemParams:
        """The plant for this task: tip mass set, operating range checked."""
        params = apply_overrides(params, {"arm.tip_mass_kg": float(self.tip_mass_kg)}).validate()
        params.check_angle_range(self.initial_angle_rad, math.radians(self.final_angle_deg))
        return params


REFERENCE_CASE = ArmTask()  # the study's reference case: 20 deg rise from -20 to 0 deg, 2.2 kg, 0.5 s

#: Where a rise of the condition grid is placed: the study gives its reference case (-20 -> 0 deg) but not
#: where the grid's larger rises start or end (docs/model.md section 12). Both readings keep the reference
#: case as it is; each names the angle it fixes.
RISE_PLACEMENTS: dict[str, tuple[str, float]] = {
    "start_at_-20": ("start", -20.0),  # every rise starts where the reference case does (the -v1 envs)
    "end_at_0": ("end", 0.0),  # every rise ends where the reference case does (the -v0 envs)
}
DEFAULT_RISE_PLACEMENT = "start_at_-20"  # the latest env version's (orv_gym.versions)


def placed_task(rise_deg: float, tip_mass_kg: float, placement: str, period_s: float | None = None,
                hold_s: float = 0.0) -> ArmTask:
    """The rise ``rise_deg`` at ``tip_mass_kg`` placed by ``placement`` (a key of :data:`RISE_PLACEMENTS`)."""
    if placement not in RISE_PLACEMENTS:
        raise ParameterError(f"unknown rise placement {placement!r}; known: {sorted(RISE_PLACEMENTS)}")
    anchor, angle = RISE_PLACEMENTS[placement]
    final = angle + rise_deg if anchor == "start" else angle
    return ArmTask(rise_deg=rise_deg, tip_mass_kg=tip_mass_kg, final_angle_deg=final,
                   period_s=REFERENCE_CASE.period_s if period_s is None else period_s, hold_s=hold_s)
REFERENCE_CONDITION = (REFERENCE_CASE.rise_deg, REFERENCE_CASE.tip_mass_kg)  # (rise deg, tip mass kg)
STUDY_PERIOD_S = REFERENCE_CASE.period_s

# the study's parametric grid and sweeps
PAPER_RISES_DEG = (20.0, 25.0, 30.0, 35.0, 40.0, 45.0)
PAPER_MASSES_KG = (1.0, 1.4, 1.8, 2.2)
KTH_SWEEP = (1.0, 0.95, 0.9, 0.85, 0.8, 0.6, 0.4)
# The envs' default task distribution (the benchmark task): the study's rises
# with tip masses from 1.4 kg, where muscle 2 is recruited in most episodes
# (benchmarks/task_distribution.py measures the fraction), and its grid.
BENCHMARK_MASS_RANGE_KG = (1.4, 2.2)  # the -v0 envs' (rises ending at 0 deg recruit in 78 % of its episodes)
# the -v1 envs' default task distribution: the study's own ranges (rises starting at -20 deg recruit in most)
STUDY_MASS_RANGE_KG = (min(PAPER_MASSES_KG), max(PAPER_MASSES_KG))
BENCHMARK_MASSES_KG = (1.4, 1.6, 1.8, 2.0, 2.2)
QN_SWEEP_LPM = (4.0, 8.0, 16.0, 32.0, 63.0)
# the held-out test grid of the benchmark task (see VALIDATION_CONDITIONS below)
TEST_RISES_DEG = (22.0, 27.0, 32.0, 38.0, 44.0)
TEST_MASSES_KG = (1.5, 1.7, 1.9, 2.1)
# a finer grid over the same ranges (2.5 deg x 0.2 kg)
FINE_RISES_DEG = tuple(float(v) for v in np.round(np.arange(20.0, 45.0 + 1e-9, 2.5), 6))
FINE_MASSES_KG = tuple(float(v) for v in np.round(np.arange(1.0, 2.2 + 1e-9, 0.2), 6))
# Bundles of three muscles (the envs' ``units=3``; docs/model.md, section 13): the same rises, placed as the
# -v1 envs place them, with tip masses where every episode recruits at least two muscles and about half recruit
# the third (benchmarks/task_distribution.py --units 3 measures the shares and checks the rule). Its benchmark
# grid, and a held-out test grid and a validation set built as the two-muscle ones are (the test and
# validation masses at the same relative places in the range, off the benchmark grid).
UNITS3_MASS_RANGE_KG = (1.7, 3.4)
UNITS3_BENCHMARK_MASSES_KG = (1.7, 2.125, 2.55, 2.975, 3.4)
UNITS3_TEST_MASSES_KG = (1.95, 2.3, 2.8, 3.15)
UNITS3_VALIDATION_MASSES_KG = (1.95, 2.8, 3.15)
# named grids: name -> (rises deg, tip masses kg)
GRIDS: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    "reference": ((REFERENCE_CONDITION[0],), (REFERENCE_CONDITION[1],)),
    "paper": (PAPER_RISES_DEG, PAPER_MASSES_KG),
    "benchmark": (PAPER_RISES_DEG, BENCHMARK_MASSES_KG),
    "fine": (FINE_RISES_DEG, FINE_MASSES_KG),
    "test": (TEST_RISES_DEG, TEST_MASSES_KG),
    "benchmark_units3": (PAPER_RISES_DEG, UNITS3_BENCHMARK_MASSES_KG),
    "test_units3": (TEST_RISES_DEG, UNITS3_TEST_MASSES_KG),
}
# Three disjoint uses of the benchmark task, so that a learned policy's or a
# tuned k_th's test score is on conditions nothing was fitted or selected on:
# * validation (the k_th / hyperparameter searches' objective and the
#   training's periodic evaluation, which picks best_model.zip): 3 rises x 3 masses;
# * test (the held-out grid of the learned-control results, `--grid test`):
#   its rises are on no other grid or set, its masses on neither the benchmark
#   nor the fine grid;
# * training draws tasks uniformly from the benchmark ranges (a continuum, so
#   it sees no grid point exactly).
#: the validation task set: 9 (rise deg, tip mass kg) conditions inside the benchmark task
VALIDATION_CONDITIONS: tuple[tuple[float, float], ...] = tuple(
    (rise, mass) for rise in (23.0, 33.0, 42.0) for mass in (1.5, 1.9, 2.1)
)
#: the conditions of the training's periodic evaluation: the validation set
TRAINING_EVAL_CONDITIONS = VALIDATION_CONDITIONS
UNITS3_VALIDATION_CONDITIONS: tuple[tuple[float, float], ...] = tuple(
    (rise, mass) for rise in (23.0, 33.0, 42.0) for mass in UNITS3_VALIDATION_MASSES_KG
)
# the validation set of each bundle size with a task of its own (others use the two-muscle one)
VALIDATION_CONDITIONS_BY_UNITS: dict[int, tuple[tuple[float, float], ...]] = {
    2: VALIDATION_CONDITIONS, 3: UNITS3_VALIDATION_CONDITIONS,
}


def validation_conditions(units: int = 2) -> tuple[tuple[float, float], ...]:
    """The validation set of a bundle of ``units`` muscles (the two-muscle set for sizes without a task)."""
    return VALIDATION_CONDITIONS_BY_UNITS.get(int(units), VALIDATION_CONDITIONS)


def is_reference_condition(rise_deg: float, tip_mass_kg: float, period_s: float = STUDY_PERIOD_S) -> bool:
    """Whether (rise, tip mass, period) is the study's reference case (to 1e-9)."""
    return (abs(rise_deg - REFERENCE_CONDITION[0]) < 1e-9 and abs(tip_mass_kg - REFERENCE_CONDITION[1]) < 1e-9
            and abs(period_s - STUDY_PERIOD_S) < 1e-9)


def condition_grid(
    rises_deg=PAPER_RISES_DEG, masses_kg=PAPER_MASSES_KG, period_s: float = STUDY_PERIOD_S,
    placement: str = DEFAULT_RISE_PLACEMENT,
) -> list[ArmTask]:
    """The study's parametric grid: every rise x tip mass, each placed by ``placement`` (:data:`RISE_PLACEMENTS`)."""
    return [placed_task(r, m, placement, period_s) for r in rises_deg for m in masses_kg]

"""Normalized scores: the share of the gap between a reference and the per-task bound that a policy closes.

Per condition (a task: ``(dtheta_deg, mass_kg)``) and policy, with R the episode return (higher is better;
the env's returns are negative)::

    score = (R_policy - R_ref) / (R_bound - R_ref)

0 is the reference's return, 1 the bound's (the best open-loop command found on that condition); below 0 is
worse than the reference (unbounded below). The reference is either the best global fixed ``k_th`` or the
per-task ``k_th`` table; the same function serves both, called once per reference.

Rules (``tol(x) = rel * |x| + abs``, :class:`ScoreTolerance`, default ``rel = 1e-9``, ``abs = 1e-12``). The
default assumes the reference, the bound and the policies were rolled out on one machine: the plant is
deterministic there (the same actions give bit-identical returns), so two returns closer than 1e-9 of their size
differ by summation order only; a zero gap in practice is a bound that never left its warm start at the
reference's own command. For returns gathered from different machines, widen it to the cross-machine bound of the
deterministic rows (``ScoreTolerance(rel=1e-6)``, benchmarks/results/reproducibility.json).

* **Zero gap** (``|R_bound - R_ref| <= tol(R_ref)``): the condition is *left out* of the score matrix for
  every policy scored against that reference, and listed (:attr:`ScoreMatrix.zero_gap`) with each policy's
  shortfall ``R_ref - R_policy`` there. Why: the bound found nothing better than the reference, so there is no
  gap to close: the ratio is 0/0 for a policy that ties the reference and -inf for one below it. Any finite
  stand-in (1 for a tie, 0 otherwise) would put an indicator among continuous shares and move the IQM and the
  profile by an amount set by the convention, not by the policies. The gap depends on the reference and the
  bound only, not on the policy, so leaving the column out drops the same condition for every policy scored
  against that reference: their score matrices keep the same tasks, which the probability of improvement
  needs. Nothing is hidden: the count and the shortfalls are reported.
* **Bound below the reference** (``R_bound < R_ref - tol``): :class:`BoundNotConvergedError` naming the
  condition. On a deterministic plant every policy's roll-out is an open-loop command, so the bound must be at
  least every evaluated policy's return; the reference is an evaluated policy.
* **Policy above the bound** (``R_policy > R_bound + tol(R_bound)``): :class:`BoundNotConvergedError` naming the
  condition and the seed, for the same reason (restart or warm-start the bound from that roll-out). Within the
  tolerance above the bound, the score is 1 exactly (a tie with the bound): the raw ratio there could exceed 1
  by ``tol / gap``, which is not small when the gap itself is only a few tolerances wide.
* **NaN or infinite returns**, and **condition sets that do not match** (a condition missing from the
  policy, a seed, the reference or the bound): :class:`ScoreError` naming the condition.

Pure functions of plain mappings ``{(dtheta_deg, mass_kg): return}`` (keys converted to floats, so ``"20.0"``
from a CSV and ``20`` are one condition); nothing here runs an env. The aggregate (:func:`aggregate_scores`)
uses rliable's estimators from :mod:`orv_gym.sweeps.stats`.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..sweeps import stats

Condition = tuple[float, float]  # (dtheta_deg, mass_kg)
Returns = Mapping[Any, float]  # {condition: episode return}; keys are normalized by condition_key


class ScoreError(ValueError):
    """Inputs the normalized score cannot take: NaN returns, mismatched condition sets, bad keys."""


class BoundNotConvergedError(ScoreError):
    """A policy (or the reference) beats the bound on a condition: the bound has not converged there."""


@dataclass(frozen=True)
class ScoreTolerance:
    """``tol(x) = rel * |x| + abs``: how close two returns must be to count as equal."""

    rel: float = 1e-9
    abs: float = 1e-12

    def __post_init__(self) -> None:
        for name in ("rel", "abs"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ScoreError(f"ScoreTolerance.{name} must be a finite number >= 0, got {v!r}")

    def of(self, value: float) -> float:
        return self.rel * abs(value) + self.abs


DEFAULT_TOLERANCE = ScoreTolerance()


def condition_key(condition: Any) -> Condition:
    """A condition as ``(dtheta_deg, mass_kg)`` floats; a clear error for anything else."""
    try:
        rise, mass = condition
        key = (float(rise), float(mass))
    except (TypeError, ValueError):
        raise ScoreError(f"a condition must be a (dtheta_deg, mass_kg) pair of numbers, got {condition!r}") from None
    if not all(math.isfinite(v) for v in key):
        raise ScoreError(f"a condition must be finite, got {condition!r}")
    return key


def fmt_condition(c: Condition) -> str:
    return f"(dtheta_deg={c[0]:g}, mass_kg={c[1]:g})"


def _returns(returns: Returns, what: str) -> dict[Condition, float]:
    """``returns`` with normalized keys and float values; a clear error for NaN, inf, non-numbers or duplicates."""
    if not isinstance(returns, Mapping):
        raise ScoreError(f"{what}: expected a mapping {{(dtheta_deg, mass_kg): return}}, got {type(returns).__name__}")
    out: dict[Condition, float] = {}
    for raw, value in returns.items():
        c = condition_key(raw)
        if c in out:
            raise ScoreError(f"{what}: condition {fmt_condition(c)} given twice (keys {raw!r} and an earlier one)")
        try:
            r = float(value)
        except (TypeError, ValueError):
            raise ScoreError(f"{what}: the return at {fmt_condition(c)} is not a number: {value!r}") from None
        if not math.isfinite(r):
            raise ScoreError(f"{what}: the return at {fmt_condition(c)} is {r!r} (returns must be finite)")
        out[c] = r
    return out


def _select(returns: dict[Condition, float], conditions: Sequence[Condition], what: str) -> dict[Condition, float]:
    missing = [c for c in conditions if c not in returns]
    if missing:
        names = ", ".join(fmt_condition(c) for c in missing)
        raise ScoreError(f"{what}: no return for {len(missing)} condition(s): {names}")
    return {c: returns[c] for c in conditions}


def _same_conditions(named: Mapping[str, dict[Condition, float]]) -> list[Condition]:
    """The one condition set all the mappings share (sorted); a clear error naming what each one lacks."""
    union = sorted(set().union(*(set(m) for m in named.values())))
    problems = []
    for what, m in named.items():
        missing = [c for c in union if c not in m]
        if missing:
            problems.append(f"{what} lacks {', '.join(fmt_condition(c) for c in missing)}")
    if problems:
        raise ScoreError("mismatched condition sets: " + "; ".join(problems)
                         + " (pass conditions=... to score a common subset)")
    return union


def _gap(r_ref: float, r_bound: float, where: str, tol: ScoreTolerance) -> float | None:
    """R_bound - R_ref, None for a zero gap; :class:`BoundNotConvergedError` for a bound below the reference."""
    gap = r_bound - r_ref
    eps = tol.of(r_ref)
    if gap < -eps:
        raise BoundNotConvergedError(
            f"bound not converged{where}: its return {r_bound!r} is below the "
            f"reference's {r_ref!r} (the bound must be >= every evaluated policy; restart or warm-start it)")
    return None if gap <= eps else gap


def normalized_score(r_policy: float, r_ref: float, r_bound: float, *, condition: Any = None,
                     seed: Hashable | None = None, tol: ScoreTolerance = DEFAULT_TOLERANCE) -> float | None:
    """The share of the gap closed on one condition; None for a zero gap (the module's rules).

    ``condition`` and ``seed`` only name the case in error messages.
    """
    where = "" if condition is None else f" at {fmt_condition(condition_key(condition))}"
    who = "" if seed is None else f" (seed {seed!r})"
    for name, v in (("policy", r_policy), ("reference", r_ref), ("bound", r_bound)):
        if not (isinstance(v, (int, float, np.floating, np.integer)) and math.isfinite(float(v))):
            raise ScoreError(f"the {name}'s return{where}{who} is {v!r} (returns must be finite numbers)")
    r_policy, r_ref, r_bound = float(r_policy), float(r_ref), float(r_bound)
    gap = _gap(r_ref, r_bound, where, tol)
    if r_policy > r_bound + tol.of(r_bound):
        raise BoundNotConvergedError(
            f"bound not converged{where}: the policy{who} returns {r_policy!r}, above the bound's {r_bound!r} "
            "(the bound must be >= every evaluated policy; warm-start it from that policy's roll-out)")
    if gap is None:
        return None
    if r_policy >= r_bound:  # within the tolerance above the bound: a tie with it
        return 1.0
    return (r_policy - r_ref) / gap


@dataclass(frozen=True)
class ZeroGapCondition:
    """A condition left out because the bound ties the reference; each run's shortfall R_ref - R_policy there."""

    condition: Condition
    reference_return: float
    bound_return: float
    shortfall: tuple[float, ...]  # per run (seed), in ScoreMatrix.seeds order

    def to_dict(self) -> dict[str, Any]:
        return {"dtheta_deg": self.condition[0], "mass_kg": self.condition[1],
                "reference_return": self.reference_return, "bound_return": self.bound_return,
                "shortfall": list(self.shortfall)}


@dataclass(frozen=True)
class ScoreMatrix:
    """Normalized scores of one policy group against one reference: (seeds, conditions with a gap)."""

    scores: np.ndarray  # (len(seeds), len(conditions))
    seeds: tuple[Hashable, ...]
    conditions: tuple[Condition, ...]  # the columns: the scored conditions, sorted
    zero_gap: tuple[ZeroGapCondition, ...] = field(default=())

    def by_seed(self) -> dict[Hashable, dict[Condition, float]]:
        return {s: dict(zip(self.conditions, (float(v) for v in row), strict=True))
                for s, row in zip(self.seeds, self.scores, strict=True)}

    def to_dict(self) -> dict[str, Any]:
        return {"seeds": [str(s) for s in self.seeds],
                "conditions": [list(c) for c in self.conditions],
                "scores": self.scores.tolist(),
                "zero_gap_conditions": [z.to_dict() for z in self.zero_gap]}


def normalized_scores(policy: Returns, reference: Returns, bound: Returns, *, conditions: Sequence[Any] | None = None,
                      tol: ScoreTolerance = DEFAULT_TOLERANCE) -> ScoreMatrix:
    """One run's scores: :func:`score_matrix` of ``{0: policy}`` (a deterministic yardstick, one seed)."""
    return score_matrix({0: policy}, reference, bound, conditions=conditions, tol=tol)


def score_matrix(policy_by_seed: Mapping[Hashable, Returns], reference: Returns, bound: Returns, *,
                 conditions: Sequence[Any] | None = None, tol: ScoreTolerance = DEFAULT_TOLERANCE) -> ScoreMatrix:
    """The (seed x condition) normalized-score matrix of a policy group against one reference.

    ``policy_by_seed``: ``{seed: {(dtheta_deg, mass_kg): return}}``; ``reference`` and ``bound``:
    ``{(dtheta_deg, mass_kg): return}``. Without ``conditions`` every mapping must hold the same conditions;
    with it, each must hold at least those (extra ones are ignored). Rows follow the seeds in sorted order
    (insertion order if they do not sort), columns the scored conditions, sorted; zero-gap conditions are
    left out and listed (module docstring).
    """
    if not isinstance(policy_by_seed, Mapping) or not policy_by_seed:
        raise ScoreError("policy_by_seed: expected a non-empty mapping {seed: {(dtheta_deg, mass_kg): return}}")
    try:
        seeds: list[Hashable] = sorted(policy_by_seed)  # type: ignore[type-var]
    except TypeError:
        seeds = list(policy_by_seed)
    runs = {s: _returns(policy_by_seed[s], f"policy seed {s!r}") for s in seeds}
    ref = _returns(reference, "reference")
    bnd = _returns(bound, "bound")
    if conditions is None:
        named = {"reference": ref, "bound": bnd, **{f"policy seed {s!r}": r for s, r in runs.items()}}
        conds = _same_conditions(named)
    else:
        conds = sorted({condition_key(c) for c in conditions})
        if not conds:
            raise ScoreError("conditions: empty")
        ref = _select(ref, conds, "reference")
        bnd = _select(bnd, conds, "bound")
        runs = {s: _select(r, conds, f"policy seed {s!r}") for s, r in runs.items()}
    scored: list[Condition] = []
    columns: list[list[float]] = []
    zero: list[ZeroGapCondition] = []
    for c in conds:
        col = [normalized_score(runs[s][c], ref[c], bnd[c], condition=c, seed=s, tol=tol) for s in seeds]
        if col[0] is None:  # the gap is the policy's business for no seed: all None or none
            zero.append(ZeroGapCondition(c, ref[c], bnd[c], tuple(ref[c] - runs[s][c] for s in seeds)))
        else:
            scored.append(c)
            columns.append([float(v) for v in col if v is not None])
    matrix = np.array(columns, dtype=float).T if columns else np.zeros((len(seeds), 0))
    return ScoreMatrix(matrix.reshape(len(seeds), len(scored)), tuple(seeds), tuple(scored), tuple(zero))


def best_global_kth(returns_by_kth: Mapping[float, Returns]) -> tuple[float, dict[Condition, float]]:
    """The fixed ``k_th`` with the highest mean return over the conditions, and its returns: the global reference.

    Every ``k_th`` must be evaluated on the same conditions. Ties go to the lowest ``k_th`` (sorted order).
    Chosen on the conditions it is scored on, so it is the best any single constant ``k_th`` of the sweep does
    there (an upper bound for a global constant, hence a strict reference).
    """
    if not returns_by_kth:
        raise ScoreError("returns_by_kth: empty")
    table = {float(k): _returns(r, f"k_th {k!r}") for k, r in returns_by_kth.items()}
    conds = _same_conditions({f"k_th {k!r}": r for k, r in table.items()})
    if not conds:
        raise ScoreError("returns_by_kth: no conditions")
    best = max(sorted(table), key=lambda k: float(np.mean([table[k][c] for c in conds])))
    return best, dict(table[best])


def _common_conditions(groups: Mapping[str, ScoreMatrix]) -> tuple[Condition, ...]:
    named = list(groups.items())
    first_name, first = named[0]
    for name, g in named[1:]:
        if g.conditions != first.conditions:
            only_a = sorted(set(first.conditions) - set(g.conditions))
            only_b = sorted(set(g.conditions) - set(first.conditions))
            raise ScoreError(
                f"groups {first_name!r} and {name!r} are scored on different conditions (only in {first_name!r}: "
                f"{', '.join(map(fmt_condition, only_a)) or 'none'}; only in {name!r}: "
                f"{', '.join(map(fmt_condition, only_b)) or 'none'}); score them against the same reference and bound")
    return first.conditions


def aggregate_scores(learned: Mapping[str, ScoreMatrix], yardsticks: Mapping[str, ScoreMatrix], *,
                     taus: Sequence[float] | np.ndarray | None = None, reps: int = 2000, confidence: float = 0.95,
                     seed: int = 0) -> dict[str, Any]:
    """rliable's aggregates of the groups' score matrices against one reference, as a JSON-ready dict.

    Per group (learned and yardstick): the IQM over (seed, condition) with its stratified bootstrap CI and the
    performance profile with its CI band, on one threshold grid (``taus``; default 101 points spanning every
    group's scores, :func:`orv_gym.sweeps.stats.tau_grid`); per (learned group, yardstick): the probability of
    improvement P(learned > yardstick) with its CI. Every group must be scored on the same conditions (against
    the same reference and bound). Each estimate uses the same bootstrap ``seed``.
    """
    groups = {**learned, **yardsticks}
    if not learned:
        raise ScoreError("aggregate_scores: no learned group")
    clash = set(learned) & set(yardsticks)
    if clash:
        raise ScoreError(f"aggregate_scores: names used for both a learned group and a yardstick: {sorted(clash)}")
    conds = _common_conditions(groups)
    if not conds:
        raise ScoreError("aggregate_scores: every condition has a zero gap against this reference; nothing to score")
    grid = stats.tau_grid(*(g.scores for g in groups.values())) if taus is None else stats.check_taus(taus)
    out_groups = {}
    for name, g in groups.items():
        out_groups[name] = {
            "kind": "learned" if name in learned else "yardstick",
            "runs": len(g.seeds),
            "iqm": stats.iqm_estimate(g.scores, reps=reps, confidence=confidence, seed=seed).to_dict(),
            "performance_profile": stats.performance_profile_estimate(
                g.scores, grid, reps=reps, confidence=confidence, seed=seed).to_dict(),
        }
    improvement = {
        f"{a} > {b}": stats.probability_of_improvement_estimate(
            learned[a].scores, yardsticks[b].scores, reps=reps, confidence=confidence, seed=seed).to_dict()
        for a in learned for b in yardsticks
    }
    first = next(iter(groups.values()))
    return {
        "conditions": [list(c) for c in conds],
        "zero_gap_conditions": [[z.condition[0], z.condition[1]] for z in first.zero_gap],
        "groups": out_groups,
        "probability_of_improvement": improvement,
    }

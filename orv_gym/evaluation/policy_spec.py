"""What a policy to evaluate is: :class:`PolicySpec`, the baseline's spec, and the checks across an evaluation's specs.

A spec is plain data (picklable: no model objects), so a worker process can
rebuild the policy from it (:mod:`.actors`). Specs come from the command
line's text (:mod:`.spec_parsing`) and, for trained models, from their run
folders (:mod:`.model_loading`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from ..params import CONTROLLER_LAWS
from ..versions import LATEST_VERSION, VERSIONS, parse_env_id
from ..versions import env_id as versioned_env_id
from .conditions import EvaluationError

# env kwargs that the evaluation sets itself (the condition) or that make no sense here
FORCED_ENV_KWARGS = ("dtheta_deg", "mass_kg", "period_s", "render_mode")
RANDOMIZATION_ENV_KWARGS = ("obs_noise", "randomize")
DEFAULT_UNITS = 2  # the envs' default bundle (the study's)
MAX_UNITS = 16  # SystemParams.validate's limit


@dataclass(frozen=True)
class PolicySpec:
    """What a worker needs to rebuild a policy (picklable: no model objects)."""

    label: str
    kind: str  # "baseline" | "learned" | "table" (the per-task k_th table, orv_gym.yardsticks.table)
    kth: float = 1.0
    controller: str = "corrected"  # baseline: its law
    model_path: str | None = None
    algo: str | None = None
    env_id: str | None = None  # learned: the run's env id
    version: str = LATEST_VERSION  # baseline: the env version it runs on (learned: from env_id)
    units: int = DEFAULT_UNITS  # baseline: the bundle's muscles (learned: from env_kwargs)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    vecnormalize_path: str | None = None
    source: str = "baseline"
    table_path: str | None = None  # table: its file (None: the shipped table of the valve and bundle size)
    energy_weight: float | None = None  # table: the family member (None: the table's own, the env's weight)

    def valves(self, requested: Sequence[str]) -> list[str]:
        if self.kind in ("baseline", "table"):
            return list(requested)
        return [v for v in requested if parse_env_id(str(self.env_id))[0] == v]

    def env_setup(self, valve: str) -> tuple[str, dict[str, Any]]:
        """(env id, env kwargs) of this policy on ``valve``, before the condition is set."""
        if self.kind == "baseline":
            # the baseline runs inside the env (residual mode, zero action): in
            # float64 on the same control grid, so it reproduces
            # orv-simulate exactly; orv_gym.baseline_policy.BaselinePolicy
            # (direct mode, float32 observations) agrees to ~1e-7 (tests)
            return versioned_env_id(valve, self.version), {"action_mode": "residual", "kth": self.kth,
                                                            "controller": self.controller, "units": self.units}
        if self.kind == "table":
            # the table's k_th is the threshold action of every step (orv_gym.yardsticks.table.KthTablePolicy)
            return versioned_env_id(valve, self.version), {"action_mode": "threshold", "controller": self.controller,
                                                            "units": self.units}
        return str(self.env_id), dict(self.env_kwargs)

    @property
    def n_units(self) -> int:
        """The muscles of the bundle this policy runs on."""
        return self.units if self.kind != "learned" else int(self.env_kwargs.get("units", DEFAULT_UNITS))

    @property
    def env_version(self) -> str:
        """The env version this policy runs on."""
        return self.version if self.kind != "learned" else parse_env_id(str(self.env_id))[1]

    @property
    def action_mode(self) -> str:
        if self.kind == "baseline":
            return "residual"
        if self.kind == "table":
            return "threshold"
        return str(self.env_kwargs.get("action_mode", "direct"))

    @property
    def row_kth(self) -> float:
        """The k_th in the rows: NaN where it is chosen per task (the table; a residual on ``kth="table"``)."""
        if self.kind == "baseline":
            return self.kth
        kth = self.env_kwargs.get("kth", 1.0)
        return math.nan if self.kind == "table" or kth == "table" else float(kth)

    @property
    def kth_per_task(self) -> bool:
        """Whether the baseline's k_th is chosen per task (the table, or a residual on ``kth="table"``)."""
        return self.kind == "table" or self.env_kwargs.get("kth") == "table"

    @property
    def row_controller(self) -> str:
        """The baseline law in the row: the baseline's own, or the one under a learned residual/threshold policy."""
        return self.controller if self.kind != "learned" else str(self.env_kwargs.get("controller", "corrected"))


def baseline_label(kth: float, controller: str = "corrected") -> str:
    parts = [] if controller == "corrected" else [f"controller={controller}"]
    if kth != 1.0:
        parts.append(f"kth={kth:g}")
    return "baseline" + (":" + ",".join(parts) if parts else "")


def _check_units(units: Any, name: str) -> None:
    if isinstance(units, bool) or not isinstance(units, int) or not 2 <= units <= MAX_UNITS:
        raise EvaluationError(f"{name} must be an integer in 2..{MAX_UNITS}, got {units!r}")


def baseline_spec(kth: float = 1.0, controller: str = "corrected", version: str = LATEST_VERSION,
                  units: int = DEFAULT_UNITS) -> PolicySpec:
    if not (isinstance(kth, (int, float)) and math.isfinite(kth) and 0.0 < kth <= 1.0):
        raise EvaluationError(f"baseline k_th must be in (0, 1], got {kth!r}")
    if controller not in CONTROLLER_LAWS:
        raise EvaluationError(f"baseline controller must be one of {', '.join(CONTROLLER_LAWS)}, got {controller!r}")
    if version not in VERSIONS:
        raise EvaluationError(f"env version must be one of {', '.join(sorted(VERSIONS))}, got {version!r}")
    _check_units(units, "units")
    return PolicySpec(label=baseline_label(float(kth), controller), kind="baseline", kth=float(kth),
                      controller=controller, version=version, units=units)


def table_label(energy_weight: float | None = None, table_path: str | None = None) -> str:
    parts = ["kth=table"]
    if table_path is not None:
        parts.append(f"table={table_path}")
    if energy_weight is not None:
        parts.append(f"weight={energy_weight:g}")
    return "baseline:" + ",".join(parts)


def table_spec(energy_weight: float | None = None, table_path: str | None = None, controller: str = "corrected",
               version: str = LATEST_VERSION, units: int = DEFAULT_UNITS) -> PolicySpec:
    """The baseline with k_th from a per-task table (the shipped one of the valve and bundle size by default)."""
    if energy_weight is not None and not (isinstance(energy_weight, (int, float)) and math.isfinite(energy_weight)
                                          and energy_weight >= 0):
        raise EvaluationError(f"the table's energy weight must be a finite number >= 0, got {energy_weight!r}")
    if controller != "corrected":
        raise EvaluationError(f"the k_th tables are tuned for the corrected law, got controller={controller!r}")
    if version not in VERSIONS:
        raise EvaluationError(f"env version must be one of {', '.join(sorted(VERSIONS))}, got {version!r}")
    _check_units(units, "units")
    return PolicySpec(label=table_label(energy_weight, table_path), kind="table", kth=float("nan"),
                      controller=controller, version=version, units=units, table_path=table_path,
                      energy_weight=None if energy_weight is None else float(energy_weight), source="table")


def env_version_of(specs: Sequence[PolicySpec], requested: str | None) -> str:
    """The env version the baselines run on: ``requested``, else the learned policies' (one version), else the latest.

    Every learned policy must be on that version: a table that mixed plants would compare nothing.
    """
    learned = sorted({s.env_version for s in specs if s.kind == "learned"})
    if requested is not None and requested not in VERSIONS:
        raise EvaluationError(f"--env-version must be one of {', '.join(sorted(VERSIONS))}, got {requested!r}")
    version = requested or (learned[0] if len(learned) == 1 else LATEST_VERSION)
    if learned and learned != [version]:
        raise EvaluationError(f"the policies were trained on env versions {', '.join(learned)} and the baselines "
                              f"would run on {version}: evaluate one env version at a time (--env-version)")
    return version


def units_of(specs: Sequence[PolicySpec], requested: int | None) -> int:
    """The bundle size the baselines run with: ``requested``, else the learned policies' (one size), else 2.

    Every learned policy must have that many muscles (its run's ``units`` env kwarg), for the same reason
    as :func:`env_version_of`.
    """
    learned = sorted({s.n_units for s in specs if s.kind == "learned"})
    if requested is not None:
        _check_units(requested, "--units")
    units = requested or (learned[0] if len(learned) == 1 else DEFAULT_UNITS)
    if learned and learned != [units]:
        raise EvaluationError(f"the policies were trained with units = {', '.join(map(str, learned))} and the "
                              f"baselines would run with {units}: evaluate one bundle size at a time (--units)")
    return units


def unique_labels(specs: Sequence[PolicySpec]) -> list[PolicySpec]:
    """The specs with every repeated label made unique (``label#2``, ``label#3``, ...)."""
    out: list[PolicySpec] = []
    seen: dict[str, int] = {}
    for s in specs:
        n = seen.get(s.label, 0) + 1
        seen[s.label] = n
        out.append(s if n == 1 else replace(s, label=f"{s.label}#{n}"))
    return out


def evaluation_env_kwargs(spec: PolicySpec, valve: str, keep_randomization: bool = False,
                          extra: dict[str, Any] | None = None) -> tuple[str, dict[str, Any]]:
    """The env id and kwargs a roll-out of ``spec`` on ``valve`` uses (the condition is set per reset)."""
    env_id, kwargs = spec.env_setup(valve)
    for key in FORCED_ENV_KWARGS:
        kwargs.pop(key, None)
    if not keep_randomization:
        for key in RANDOMIZATION_ENV_KWARGS:
            kwargs.pop(key, None)
    if extra:
        kwargs.update(extra)
    return env_id, kwargs

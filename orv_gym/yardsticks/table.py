"""The per-task k_th table: the baseline with its priming threshold chosen from the task, a deployable yardstick.

A table holds, for every point of a tuning grid of tasks (rise x tip mass),
the baseline's episode terms at every k_th of a fine sweep (IAE, supply
energy, failure; :mod:`orv_gym.yardsticks.kth_sweep`). For a task it picks the
k_th that minimizes an *interpolated objective*: the objective of an
efficiency weight ``w``, ``J_w(k) = tracking x IAE(k) + w x E_supply(k) +
failure x failed(k)`` (the env's negative return for ``w`` = the env's
``reward_energy``), read off the tuning points around the task.

Why curves and not a k_th per grid point: the objective against k_th is
piecewise flat with cliffs (a 0.04 step can cost 40x), and the cliffs move with
the task. Interpolating the best k_th of the corners lands on the wrong side of
a cliff. Combining the corners' whole curves and taking the k_th that is good
for all of them stays on the safe side. The schemes (``SCHEMES``):

* ``nearest``: the nearest tuning point's best k_th;
* ``mean``: the bilinear mean of the corners' objective curves;
* ``regret``: the bilinear mean of the corners' relative regret curves
  ``(J_i(k) - min J_i) / min J_i``, so that a hard corner's large objective
  does not outvote the others;
* ``minimax``: the largest relative regret over the corners that carry weight.

Each of them can be made wary of cliffs (``guard`` > 0): a corner's curve is
replaced by its worst value within ``guard`` of each k_th. Outside the tuning
grid a task is clamped onto the grid's edge. The shipped tables name the
scheme and guard that did best on a validation draw of tasks
(``benchmarks/kth_table.py``), disjoint from the tuning grid and from the test
grid.

A table is used as a policy (:class:`KthTablePolicy`, SB3's ``predict``) in the
env's ``action_mode="threshold"``, sending one constant action per episode.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic_files import atomic_save
from ..envs.kernel import ANGLE_SCALE, MASS_SCALE
from .kth_sweep import action_of_kth

SCHEMES = ("nearest", "mean", "regret", "minimax")
TASK_DECIMALS = 4  # the task read from the observation is rounded to 1e-4 deg and 1e-4 kg
FORMAT = "orv_gym.kth_table/1"
VALVES = ("orv", "mvs")


class TableError(ValueError):
    """A k_th table that cannot be used: missing file, wrong valve or units, NaN, bad shape; the message names it."""


@dataclass(frozen=True)
class KthTable:
    """Constant-k_th episode terms on a grid of tasks, and how to choose k_th between them.

    Arrays ``iae``, ``energy_supply_j``, ``work_j``, ``energy_in_j`` and
    ``failed`` have shape (rises, masses, k_th values).
    """

    valve: str
    units: int
    version: str
    rises_deg: np.ndarray
    masses_kg: np.ndarray
    kth: np.ndarray
    iae: np.ndarray
    energy_supply_j: np.ndarray
    work_j: np.ndarray
    energy_in_j: np.ndarray
    failed: np.ndarray
    reward_tracking: float = 100.0
    reward_energy: float = 1.0e-3  # the env's default weight: the table's own objective
    reward_failure: float = 1.0
    scheme: str = "regret"
    guard: float = 0.0
    energy_weights: tuple[float, ...] = ()  # the family's weights (the frontier), beside reward_energy
    notes: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.validate()

    # ------------------------------------------------------------------ validation
    def validate(self) -> None:
        if self.valve not in VALVES:
            raise TableError(f"table valve must be one of {VALVES}, got {self.valve!r}")
        if not (isinstance(self.units, (int, np.integer)) and 2 <= int(self.units) <= 16):
            raise TableError(f"table units must be a whole number in [2, 16], got {self.units!r}")
        if self.scheme not in SCHEMES:
            raise TableError(f"table scheme must be one of {SCHEMES}, got {self.scheme!r}")
        if not (math.isfinite(self.guard) and 0.0 <= self.guard < 0.5):
            raise TableError(f"table guard must be in [0, 0.5), got {self.guard!r}")
        for name in ("rises_deg", "masses_kg", "kth"):
            axis = np.asarray(getattr(self, name), dtype=float)
            if axis.ndim != 1 or axis.size < 1 or not np.all(np.isfinite(axis)):
                raise TableError(f"table axis {name} must be a 1-D array of finite numbers, got {axis!r}")
            if axis.size > 1 and not np.all(np.diff(axis) > 0):
                raise TableError(f"table axis {name} must be strictly increasing, got {axis!r}")
        shape = (len(self.rises_deg), len(self.masses_kg), len(self.kth))
        for name in ("iae", "energy_supply_j", "work_j", "energy_in_j", "failed"):
            arr = np.asarray(getattr(self, name))
            if arr.shape != shape:
                raise TableError(f"table array {name} has shape {arr.shape}, expected {shape} (rises, masses, k_th)")
            if name != "failed" and not np.all(np.isfinite(arr)):
                bad = np.argwhere(~np.isfinite(arr))[0]
                raise TableError(f"table array {name} holds a non-finite value at rise {self.rises_deg[bad[0]]} deg, "
                                 f"mass {self.masses_kg[bad[1]]} kg, k_th {self.kth[bad[2]]}")
        for name in ("reward_tracking", "reward_energy", "reward_failure"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise TableError(f"table {name} must be a finite number >= 0, got {v!r}")
        for w in self.energy_weights:
            if not (math.isfinite(w) and w >= 0):
                raise TableError(f"table energy weights must be finite numbers >= 0, got {w!r}")

    def check_for(self, valve: str, units: int, version: str | None = None) -> None:
        """Refuse an env this table was not tuned for, naming the mismatch."""
        if valve != self.valve:
            raise TableError(f"the k_th table was tuned on the {self.valve.upper()}, not the {valve.upper()}")
        if int(units) != int(self.units):
            raise TableError(f"the k_th table was tuned for {self.units} muscles, the env has {units}")
        if version is not None and version != self.version:
            raise TableError(f"the k_th table was tuned on -{self.version}, the env is -{version}")

    # ------------------------------------------------------------------ the objective and the choice
    def objective(self, energy_weight: float | None = None) -> np.ndarray:
        """J_w(k) on every tuning point: shape (rises, masses, k_th); lower is better."""
        w = self.reward_energy if energy_weight is None else float(energy_weight)
        return objective_of(self.iae, self.energy_supply_j, self.failed, self.reward_tracking, w, self.reward_failure)

    def corners(self, dtheta_deg: float, mass_kg: float) -> list[tuple[int, int, float]]:
        """The tuning points around a task and their bilinear weights (the task clamped onto the grid)."""
        for name, v in (("dtheta_deg", dtheta_deg), ("mass_kg", mass_kg)):
            if not (isinstance(v, (int, float, np.floating)) and math.isfinite(v) and v > 0):
                raise TableError(f"the task's {name} must be a finite number > 0, got {v!r}")
        ia, fa = _cell(self.rises_deg, float(dtheta_deg))
        ib, fb = _cell(self.masses_kg, float(mass_kg))
        out: dict[tuple[int, int], float] = {}
        for da, wa in ((0, 1.0 - fa), (1, fa)):
            for db, wb in ((0, 1.0 - fb), (1, fb)):
                i = min(ia + da, len(self.rises_deg) - 1)
                j = min(ib + db, len(self.masses_kg) - 1)
                out[(i, j)] = out.get((i, j), 0.0) + wa * wb
        return [(i, j, w) for (i, j), w in out.items() if w > 0]

    def choose_index(self, dtheta_deg: float, mass_kg: float, energy_weight: float | None = None,
                     objective: np.ndarray | None = None) -> int:
        """The index into ``kth`` chosen for a task (``objective``: a precomputed :meth:`objective`)."""
        J = self.objective(energy_weight) if objective is None else objective
        return choose_from_curves(J, self.corners(dtheta_deg, mass_kg), self.kth, self.scheme, self.guard,
                                  (self.rises_deg, self.masses_kg), (float(dtheta_deg), float(mass_kg)))

    def choose(self, dtheta_deg: float, mass_kg: float, energy_weight: float | None = None) -> float:
        """The k_th the table runs for a task."""
        return float(self.kth[self.choose_index(dtheta_deg, mass_kg, energy_weight)])

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path) -> Path:
        meta = {
            "format": FORMAT, "valve": self.valve, "units": int(self.units), "version": self.version,
            "reward_tracking": self.reward_tracking, "reward_energy": self.reward_energy,
            "reward_failure": self.reward_failure, "scheme": self.scheme, "guard": self.guard,
            "energy_weights": list(self.energy_weights), "notes": self.notes,
        }
        arrays: dict[str, Any] = {name: np.asarray(getattr(self, name)) for name in _ARRAYS}

        def write(tmp: str) -> None:
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, meta=np.array(json.dumps(meta, sort_keys=True)), **arrays)

        return atomic_save(path, write)

    @classmethod
    def load(cls, path: str | Path) -> KthTable:
        path = Path(path)
        if not path.is_file():
            raise TableError(f"no k_th table file at {str(path)!r}")
        try:
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(str(data["meta"]))
                arrays = {name: np.array(data[name]) for name in _ARRAYS}
        except (OSError, ValueError, KeyError, json.JSONDecodeError) as exc:
            raise TableError(f"{str(path)!r} is not a k_th table file ({type(exc).__name__}: {exc})") from None
        if meta.get("format") != FORMAT:
            raise TableError(f"{str(path)!r} has format {meta.get('format')!r}, expected {FORMAT!r}")
        try:
            return cls(
                valve=meta["valve"], units=int(meta["units"]), version=meta["version"],
                reward_tracking=float(meta["reward_tracking"]), reward_energy=float(meta["reward_energy"]),
                reward_failure=float(meta["reward_failure"]), scheme=meta["scheme"], guard=float(meta["guard"]),
                energy_weights=tuple(float(w) for w in meta["energy_weights"]), notes=dict(meta.get("notes", {})),
                **{k: v.astype(bool) if k == "failed" else v.astype(float) for k, v in arrays.items()},
            )
        except TableError as exc:
            raise TableError(f"{str(path)!r}: {exc}") from None


_ARRAYS = ("rises_deg", "masses_kg", "kth", "iae", "energy_supply_j", "work_j", "energy_in_j", "failed")


def objective_of(iae: np.ndarray, energy_supply_j: np.ndarray, failed: np.ndarray, tracking: float,
                 energy_weight: float, failure: float) -> np.ndarray:
    """The negative episode return of the env with these reward weights, from its terms."""
    return tracking * np.asarray(iae) + energy_weight * np.asarray(energy_supply_j) + failure * np.asarray(failed)


def _cell(axis: np.ndarray, v: float) -> tuple[int, float]:
    """(lower index, fraction in [0, 1]) of ``v`` on ``axis``, clamped onto the axis."""
    axis = np.asarray(axis, dtype=float)
    if axis.size == 1 or v <= axis[0]:
        return 0, 0.0
    if v >= axis[-1]:
        return axis.size - 1, 0.0
    i = int(np.searchsorted(axis, v, side="right") - 1)
    return i, (v - axis[i]) / (axis[i + 1] - axis[i])


def guarded(curve: np.ndarray, kth: np.ndarray, guard: float) -> np.ndarray:
    """Each k_th's worst objective within ``guard`` of it (a cliff-wary curve); ``guard`` 0: the curve."""
    curve = np.asarray(curve, dtype=float)
    if guard <= 0:
        return curve
    kth = np.asarray(kth, dtype=float)
    out = np.empty_like(curve)
    for i, k in enumerate(kth):
        lo = np.searchsorted(kth, k - guard - 1e-12, side="left")
        hi = np.searchsorted(kth, k + guard + 1e-12, side="right")
        out[i] = curve[lo:hi].max()
    return out


def choose_from_curves(J: np.ndarray, corners: Sequence[tuple[int, int, float]], kth: np.ndarray, scheme: str,
                       guard: float, axes: tuple[np.ndarray, np.ndarray] | None = None,
                       task: tuple[float, float] | None = None) -> int:
    """The k_th index a scheme picks from the corners' objective curves ``J[i, j, :]`` (lowest index on ties)."""
    if scheme == "nearest":
        if axes is None or task is None:
            raise TableError("the nearest scheme needs the grid's axes and the task")
        i, j = _nearest(axes, task)
        return int(np.argmin(J[i, j]))
    curves = [(guarded(J[i, j], kth, guard), w) for i, j, w in corners if w > 0]
    if scheme == "mean":
        total = sum(w * c for c, w in curves)
        return int(np.argmin(total))
    regrets = []
    for c, w in curves:
        best = float(c.min())
        scale = best if best > 0 else 1.0
        regrets.append(((c - best) / scale, w))
    if scheme == "regret":
        return int(np.argmin(sum(w * r for r, w in regrets)))
    if scheme == "minimax":
        return int(np.argmin(np.max(np.vstack([r for r, _ in regrets]), axis=0)))
    raise TableError(f"table scheme must be one of {SCHEMES}, got {scheme!r}")


def _nearest(axes: tuple[np.ndarray, np.ndarray], task: tuple[float, float]) -> tuple[int, int]:
    """The nearest tuning point, axis by axis (lowest index on a tie)."""
    out = []
    for axis, v in zip(axes, task):
        axis = np.asarray(axis, dtype=float)
        out.append(int(np.argmin(np.abs(axis - v))))
    return out[0], out[1]


# ---------------------------------------------------------------------------- shipped tables and the policy
TABLE_FOLDER = Path(__file__).resolve().parents[2] / "docs" / "results" / "yardsticks"


def shipped_table_path(valve: str, units: int = 2, folder: Path | None = None) -> Path:
    """The shipped table of a valve and bundle size: ``docs/results/yardsticks/kth_table_<valve>_n<units>.npz``."""
    if valve not in VALVES:
        raise TableError(f"valve must be one of {VALVES}, got {valve!r}")
    return (TABLE_FOLDER if folder is None else Path(folder)) / f"kth_table_{valve}_n{int(units)}.npz"


class KthTablePolicy:
    """The baseline with k_th from a :class:`KthTable`, acting through ``action_mode="threshold"``.

    ``predict`` has SB3's signature. It reads the task (rise and tip mass) from
    the observation's ``task_rise`` / ``task_mass`` entries, looks k_th up once
    per task and sends its threshold action every step.
    """

    def __init__(self, table: KthTable, rise_index: int, mass_index: int, energy_weight: float | None = None) -> None:
        self.table = table
        self.energy_weight = table.reward_energy if energy_weight is None else float(energy_weight)
        if not (math.isfinite(self.energy_weight) and self.energy_weight >= 0):
            raise TableError(f"energy_weight must be a finite number >= 0, got {energy_weight!r}")
        self._objective = table.objective(self.energy_weight)
        self._rise_index = int(rise_index)
        self._mass_index = int(mass_index)
        self._cache: dict[tuple[float, float], np.ndarray] = {}

    @classmethod
    def from_env(cls, env: Any, table: KthTable | str | Path | None = None,
                 energy_weight: float | None = None) -> KthTablePolicy:
        """The table policy for ``env`` (its shipped table when ``table`` is None); refuses a mismatched env."""
        base = env.unwrapped
        if getattr(base, "action_mode", None) != "threshold":
            raise TableError(f"a k_th table acts in action_mode='threshold', the env is in "
                             f"{getattr(base, 'action_mode', None)!r}")
        valve = _valve_of(base)
        version = base.version.name
        if table is None:
            table = shipped_table_path(valve, base.n_units)
        if not isinstance(table, KthTable):
            table = KthTable.load(table)
        table.check_for(valve, base.n_units, version)
        layout = base.obs_layout
        return cls(table, layout.index("task_rise"), layout.index("task_mass"), energy_weight)

    def kth_for(self, dtheta_deg: float, mass_kg: float) -> float:
        return float(self.table.kth[self.table.choose_index(dtheta_deg, mass_kg, objective=self._objective)])

    def action_for(self, dtheta_deg: float, mass_kg: float) -> np.ndarray:
        key = (float(dtheta_deg), float(mass_kg))
        a = self._cache.get(key)
        if a is None:
            a = action_of_kth(self.kth_for(*key)).reshape(1)
            self._cache[key] = a
        return a

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation, dtype=np.float32)
        if obs.ndim == 1:
            return self._act(obs).copy(), state
        if obs.ndim == 2:
            return np.stack([self._act(o) for o in obs]), state
        raise TableError(f"observation must be 1-D or a 2-D batch, got shape {obs.shape}")

    def _act(self, obs: np.ndarray) -> np.ndarray:
        if not np.all(np.isfinite(obs)):
            raise TableError("the observation holds a non-finite value")
        # the observation is float32 (7 significant digits): a task given in decimals (27 deg, 1.9 kg) is read
        # back to within 1e-6 of itself, and rounded to it here, so that the table picks for the task the user
        # set exactly what it picks for the same numbers given to kth_for (a tie in the nearest scheme, a task
        # midway between tuning points, would otherwise fall either way)
        rise_deg = round(math.degrees(float(obs[self._rise_index]) * ANGLE_SCALE), TASK_DECIMALS)
        mass_kg = round(float(obs[self._mass_index]) * MASS_SCALE, TASK_DECIMALS)
        return self.action_for(rise_deg, mass_kg)


def _valve_of(base: Any) -> str:
    name = type(base).__name__.lower()
    for v in VALVES:
        if name.startswith(v):
            return v
    raise TableError(f"cannot tell the valve of env {type(base).__name__}")


def table_summary(table: KthTable, conditions: Sequence[tuple[float, float]],
                  energy_weights: Sequence[float] | None = None) -> dict[str, Any]:
    """The k_th the table picks on each condition for each energy weight (a JSON-ready mapping)."""
    weights = list(energy_weights) if energy_weights is not None else [table.reward_energy, *table.energy_weights]
    out: dict[str, Any] = {}
    for w in weights:
        J = table.objective(w)
        out[f"{w:g}"] = {f"{r:g}/{m:g}": float(table.kth[table.choose_index(r, m, objective=J)])
                         for r, m in conditions}
    return out


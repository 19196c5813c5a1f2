"""The best any controller can do, per task: the best open-loop command sequence found on the nominal plant.

On the nominal, deterministic plant a closed-loop policy's roll-out is one
open-loop command sequence, so the best sequence for a task bounds every
policy on that task. Two classes of sequence (``CLASSES``):

* ``"kth"``: a k_th schedule over time, one threshold per 1 ms step, run in the
  env's ``action_mode="threshold"`` (the baseline recruits with it). It bounds
  every k_th schedule (the learned threshold policies, the per-task table).
* ``"valve"``: the valve command(s) themselves, volts per spool per 1 ms step,
  run in ``action_mode="direct"``. It bounds everything.

The objective is the env's episode return at ``agent_dt = control_dt = 1 ms``
(``-(tracking x IAE_step + reward_energy x E_supply)`` per step and the failure
penalty), so one command per control period: a return does not depend on the
agent period, and a policy run at 5 ms is the same sequence with its actions
held (:func:`record_policy`).

Parameterization (:class:`KnotResidual`): a warm-start sequence plus a residual
that is piecewise linear in time between ``knots`` knots per command channel,
clipped to the command's range (0.4..1 for k_th; the valve's input range for
volts). Its own limit: from one warm start it only reaches sequences that
differ from it by a K-knot piecewise-linear function (30-40 ms between knots
at K = 16 over 0.5 s), clipped; a faster feature than the knot spacing can only
come from the warm start. Restarts from the best sequence found so far with
shifted knots (``knot_shift``) add another K-knot residual on top, so a chain
of restarts reaches further, never beyond what the restarts' sums can express.

Optimizer: CMA-ES from ``cma`` (well kept, handles box bounds on the
residual and restarts, derivative-free, so the cliffs of the recruitment
logic do no harm beyond its own sampling; each generation's population is one
batch of roll-outs). Every run starts with the warm start itself, so the
bound is at least the warm start's return by construction, and the warm start
is the best candidate policy on the task (:func:`optimize`).
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..envs.base import THRESHOLD_KTH_MIN
from ..evaluation.conditions import Condition
from ..model import layout as L
from ..versions import LATEST_VERSION
from ..versions import env_id as versioned_env_id

CLASSES = ("kth", "valve")
CLASS_ACTION_MODE = {"kth": "threshold", "valve": "direct"}
VALVES = ("orv", "mvs")
KTH_MAX = 1.0
DEFAULT_KNOTS = 16
DEFAULT_REWARD_ENERGY = 1.0e-3  # the envs' default reward_energy per J: their own objective (tests check it)
CONTROL_DT_S = 1.0e-3  # the envs' control period: one command per step of the bound's env


class BoundError(ValueError):
    """A bad input to the bound (class, valve, sequence, condition); the message names it."""


# ---------------------------------------------------------------------------
# the problem: which env a sequence runs in, and its command range


def check_class(klass: str) -> str:
    if klass not in CLASSES:
        raise BoundError(f"unknown sequence class {klass!r}; known: {list(CLASSES)} "
                         "('kth': a k_th schedule in threshold mode, 'valve': valve volts in direct mode)")
    return klass


def check_valve(valve: str) -> str:
    if valve not in VALVES:
        raise BoundError(f"unknown valve {valve!r}; known: {list(VALVES)}")
    return valve


def check_condition(condition: Condition | Sequence[float]) -> Condition:
    """A :class:`Condition` (or ``(rise deg, mass kg[, period s])``) with finite positive entries."""
    if not isinstance(condition, Condition):
        try:
            condition = Condition(*(float(v) for v in condition))
        except (TypeError, ValueError):
            raise BoundError(f"condition must be a Condition or (rise deg, mass kg[, period s]), got {condition!r}"
                             ) from None
    for name in ("dtheta_deg", "mass_kg", "period_s"):
        v = getattr(condition, name)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise BoundError(f"condition {name} must be a finite number > 0, got {v!r}")
    return condition


def episode_steps(condition: Condition) -> int:
    """Steps of the bound's 1 ms env on ``condition`` (the episode is the rise: no hold)."""
    return int(round(condition.period_s / CONTROL_DT_S))


def n_channels(valve: str, units: int, klass: str) -> int:
    """Command channels of a sequence: 1 k_th; one spool on the ORV, one per muscle on the MVS."""
    return 1 if klass == "kth" or valve == "orv" else int(units)


def command_range(valve: str, units: int, klass: str, version: str = LATEST_VERSION) -> tuple[float, float]:
    """(lowest, highest) command of the class: k_th 0.4..1, or the valve's input range in volts."""
    if klass == "kth":
        return THRESHOLD_KTH_MIN, KTH_MAX
    return _valve_range(valve, int(units), version)


@functools.cache
def _valve_range(valve: str, units: int, version: str) -> tuple[float, float]:
    """The env's own valve input range (its nominal parameters)."""
    import gymnasium as gym

    env = gym.make(versioned_env_id(valve, version), units=units, disable_env_checker=True)
    base: Any = env.unwrapped
    lo, hi = L.input_limits(base.nominal)
    env.close()
    return float(lo), float(hi)


@dataclass(frozen=True)
class BoundProblem:
    """One optimization: valve, bundle size, task condition, sequence class and the objective's energy weight."""

    valve: str
    units: int
    condition: Condition
    klass: str
    reward_energy: float = DEFAULT_REWARD_ENERGY
    version: str = LATEST_VERSION

    def __post_init__(self) -> None:
        check_valve(self.valve)
        check_class(self.klass)
        object.__setattr__(self, "condition", check_condition(self.condition))
        if isinstance(self.units, bool) or not isinstance(self.units, (int, np.integer)) or not 2 <= self.units <= 16:
            raise BoundError(f"units must be an integer in 2..16, got {self.units!r}")
        e = self.reward_energy
        if not (isinstance(e, (int, float)) and math.isfinite(e) and e >= 0):
            raise BoundError(f"reward_energy must be a finite number >= 0, got {e!r}")

    @property
    def steps(self) -> int:
        return episode_steps(self.condition)

    @property
    def channels(self) -> int:
        return n_channels(self.valve, self.units, self.klass)

    @property
    def limits(self) -> tuple[float, float]:
        return command_range(self.valve, self.units, self.klass, self.version)

    def make_env(self):
        """The bound's env: nominal plant, 1 ms agent period, the class's action mode, the task fixed."""
        import gymnasium as gym

        c = self.condition
        return gym.make(
            versioned_env_id(self.valve, self.version), action_mode=CLASS_ACTION_MODE[self.klass],
            units=int(self.units), dtheta_deg=c.dtheta_deg, mass_kg=c.mass_kg, period_s=c.period_s,
            reward_energy=float(self.reward_energy), max_episode_steps=10**9, disable_env_checker=True,
        )

    def check_sequence(self, sequence: Any) -> np.ndarray:
        """``sequence`` as a (steps, channels) float64 array in the command range; BoundError naming what is wrong."""
        try:
            x = np.array(sequence, dtype=float)
        except (TypeError, ValueError):
            raise BoundError(f"sequence must be an array of numbers, got {type(sequence).__name__}") from None
        T, d = self.steps, self.channels
        if x.ndim == 1 and d == 1:
            x = x.reshape(-1, 1)
        if x.shape != (T, d):
            raise BoundError(f"sequence for {self.valve} units={self.units} class {self.klass!r} on "
                             f"{self.condition.label()} must have shape ({T}, {d}) (steps, channels), got {x.shape}")
        bad = ~np.isfinite(x)
        if bad.any():
            step, ch = np.argwhere(bad)[0]
            raise BoundError(f"sequence holds {int(bad.sum())} non-finite value(s), first {float(x[step, ch])!r} "
                             f"at step {int(step)}, channel {int(ch)}")
        lo, hi = self.limits
        tol = 1e-9 * max(1.0, abs(lo), abs(hi))
        out = (x < lo - tol) | (x > hi + tol)
        if out.any():
            step, ch = np.argwhere(out)[0]
            unit = "k_th" if self.klass == "kth" else "V"
            raise BoundError(f"sequence value {float(x[step, ch])!r} {unit} at step {int(step)}, channel {int(ch)} is "
                             f"outside the class's range [{lo}, {hi}]")
        return np.clip(x, lo, hi)

    def actions(self, sequence: np.ndarray) -> np.ndarray:
        """The env actions in [-1, 1] (float64) that apply ``sequence``: the inverse of the kernel's scale_action.

        Exact where float64 allows: of the actions within a few ulps of the
        algebraic inverse, each entry takes the one the kernel maps back onto the
        recorded command bit for bit (else the nearest), so a recorded roll-out
        replays the very commands it applied.
        """
        lo, hi = self.limits
        x = np.asarray(sequence, dtype=float)
        a0 = np.clip(2.0 * (x - lo) / (hi - lo) - 1.0, -1.0, 1.0)
        best = a0
        err = np.abs(_scaled(a0, lo, hi) - x)
        for k in range(1, ULP_SEARCH + 1):
            for direction in (np.inf, -np.inf):
                a = a0
                for _ in range(k):
                    a = np.nextafter(a, direction)
                a = np.clip(a, -1.0, 1.0)
                e = np.abs(_scaled(a, lo, hi) - x)
                better = e < err
                best = np.where(better, a, best)
                err = np.where(better, e, err)
        return best


ULP_SEARCH = 4  # ulps tried on each side of the algebraic inverse


def _scaled(a: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """The kernel's map of an action onto the command (envs/kernel.py scale_action), in the same float64 steps."""
    return lo + 0.5 * (a + 1.0) * (hi - lo)


# ---------------------------------------------------------------------------
# evaluating a sequence


class SequenceEvaluator:
    """Episode returns of sequences for one problem, through one env kept open (the optimizer's inner loop)."""

    def __init__(self, problem: BoundProblem) -> None:
        self.problem = problem
        self.env = problem.make_env()
        self._base = self.env.unwrapped
        c = problem.condition
        self._options = {"dtheta_deg": c.dtheta_deg, "mass_kg": c.mass_kg, "period_s": c.period_s}
        self.evaluations = 0

    def episode_return(self, sequence: np.ndarray, checked: bool = False) -> float:
        """The env's return of ``sequence`` (checked unless ``checked``): the sum of the steps' rewards."""
        x = sequence if checked else self.problem.check_sequence(sequence)
        actions = self.problem.actions(x)
        base = self._base
        base.reset(seed=0, options=self._options)
        total = 0.0
        for a in actions:
            _obs, reward, terminated, truncated, _info = base.step(a)
            total += reward
            if terminated or truncated:
                break
        self.evaluations += 1
        return float(total)

    def close(self) -> None:
        self.env.close()


@dataclass(frozen=True)
class Replay:
    """A sequence's episode through ``gym.make``: its return and the evaluation's metrics (rollout.py)."""

    episode_return: float
    iae: float
    efficiency: float | None
    energy_in_j: float
    status: str
    steps: int
    metrics: dict[str, Any] = field(repr=False, default_factory=dict)

    def summary(self) -> dict[str, Any]:
        return {"return": self.episode_return, "iae": self.iae, "efficiency": self.efficiency,
                "energy_in_j": self.energy_in_j, "status": self.status, "steps": self.steps}


def replay(valve: str, units: int, condition: Condition | Sequence[float], klass: str, sequence: Any,
           reward_energy: float = DEFAULT_REWARD_ENERGY, version: str = LATEST_VERSION) -> Replay:
    """Run ``sequence`` (k_th per step for ``"kth"``, volts (steps, spools) for ``"valve"``) through ``gym.make``.

    The episode's return (the sum of the env's rewards), and its IAE and
    efficiency from the evaluation's own roll-out and metrics
    (:func:`orv_gym.evaluation.rollout.rollout`, ``episode_metrics``).
    """
    import gymnasium as gym

    from ..evaluation.rollout import episode_metrics, rollout

    problem = BoundProblem(check_valve(valve), units, check_condition(condition), check_class(klass),
                           reward_energy, version)
    actions = problem.actions(problem.check_sequence(sequence))

    class ReturnSum(gym.Wrapper):
        """Sums the rewards the roll-out loop drops."""

        total = 0.0
        steps = 0

        def step(self, action):
            out = self.env.step(action)
            self.total += float(out[1])
            self.steps += 1
            return out

    env = ReturnSum(problem.make_env())
    cursor = iter(actions)

    def act(_obs: np.ndarray, _first: bool) -> np.ndarray:
        return next(cursor)

    try:
        ep = rollout(env, act, problem.condition, seed=0)
    finally:
        env.close()
    m = episode_metrics(ep)
    return Replay(episode_return=float(env.total), iae=float(m["iae"]), efficiency=m["efficiency"],
                  energy_in_j=float(m["energy_in_j"]), status=str(m["status"]), steps=int(env.steps), metrics=m)


# ---------------------------------------------------------------------------
# the parameterization


@dataclass(frozen=True)
class KnotResidual:
    """``sequence(z) = clip(warm + half_range x PL(z), lo, hi)``: a K-knot piecewise-linear residual on a warm start.

    ``z`` (``knots x channels``, knot-major per channel) is in units of half the
    command range, so sigma means the same on every class. Knots sit evenly
    over the episode's steps, moved by ``knot_shift`` knot spacings (0..1);
    outside the first/last knot the residual is held. ``z = 0`` gives the warm
    start exactly.
    """

    warm: np.ndarray  # (steps, channels), in the command range
    lo: float
    hi: float
    knots: int = DEFAULT_KNOTS
    knot_shift: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.knots, bool) or not isinstance(self.knots, (int, np.integer)) or self.knots < 2:
            raise BoundError(f"knots must be an integer >= 2, got {self.knots!r}")
        if not (isinstance(self.knot_shift, (int, float)) and 0.0 <= self.knot_shift < 1.0):
            raise BoundError(f"knot_shift must be in [0, 1), got {self.knot_shift!r}")
        w = np.asarray(self.warm, dtype=float)
        if w.ndim != 2 or not np.all(np.isfinite(w)):
            raise BoundError(f"warm start must be a finite (steps, channels) array, got shape {w.shape}")
        object.__setattr__(self, "warm", w)

    @property
    def dim(self) -> int:
        return int(self.knots) * self.warm.shape[1]

    @property
    def knot_times(self) -> np.ndarray:
        """The knots' positions in steps."""
        T = self.warm.shape[0]
        spacing = (T - 1) / (self.knots - 1)
        return np.linspace(0.0, T - 1.0, self.knots) + self.knot_shift * spacing

    def residual(self, z: np.ndarray) -> np.ndarray:
        z = np.asarray(z, dtype=float)
        if z.shape != (self.dim,):
            raise BoundError(f"residual parameters must have shape ({self.dim},), got {z.shape}")
        steps = np.arange(self.warm.shape[0], dtype=float)
        knots = self.knot_times
        zk = z.reshape(self.warm.shape[1], self.knots)
        return np.stack([np.interp(steps, knots, zc) for zc in zk], axis=1)

    def sequence(self, z: np.ndarray) -> np.ndarray:
        half = 0.5 * (self.hi - self.lo)
        return np.clip(self.warm + half * self.residual(z), self.lo, self.hi)


# ---------------------------------------------------------------------------
# candidates: the known policies' roll-outs, as sequences of both classes


@dataclass
class Candidate:
    """A policy's roll-out on one condition: its return under the bound's objective and its command sequences.

    ``kth`` is set only where the roll-out is a k_th schedule of the default
    baseline (threshold mode, or the baseline with zero residual at k_th >= 0.4).
    """

    label: str
    source: str  # "baseline" | "learned" | "extra" | "bound"
    episode_return: float
    iae: float
    efficiency: float | None
    valve: np.ndarray  # (steps, spools) volts applied at each 1 ms step
    kth: np.ndarray | None  # (steps, 1) k_th at each step, or None
    native_iae: float | None = None  # the policy's IAE in its own env (agent_dt), None if that is this env
    info: dict[str, Any] = field(default_factory=dict)
    replayed: dict[str, float] = field(default_factory=dict)  # class -> the return of its sequence's replay

    def sequence(self, klass: str) -> np.ndarray | None:
        return self.kth if klass == "kth" else self.valve

    def start_return(self, klass: str) -> float:
        """What a warm start from this candidate begins at: its replay's return if known, else its own."""
        return self.replayed.get(klass, self.episode_return)

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {"label": self.label, "source": self.source, "return": self.episode_return,
                               "iae": self.iae, "efficiency": self.efficiency, "classes":
                               [k for k in CLASSES if self.sequence(k) is not None]}
        if self.native_iae is not None:
            out["native_iae"] = self.native_iae
        out.update(self.info)
        return out


def _objective_kwargs(kwargs: dict[str, Any], reward_energy: float) -> dict[str, Any]:
    """A policy's env kwargs at 1 ms with the bound's reward weights (the roll-out itself unchanged)."""
    out = {k: v for k, v in kwargs.items() if k not in ("agent_dt", "reward_tracking", "reward_energy",
                                                         "reward_failure")}
    out["reward_energy"] = float(reward_energy)
    return out


def record_policy(spec: Any, valve: str, condition: Condition, reward_energy: float = DEFAULT_REWARD_ENERGY,
                  source: str = "learned", check_native: bool = True) -> Candidate:
    """Roll out a policy spec (:mod:`orv_gym.evaluation.policies`) on ``condition``, recording every 1 ms command.

    The policy acts through its own actor (``orv_gym.evaluation.actors.make_actor``, built on its
    own env so that every trained setting is checked) on the observations of a
    1 ms env of the same settings, its action held for its agent period; the
    1 ms env runs the bound's reward weights. ``check_native``: also roll it out
    in its own env (rollout.py) and keep that IAE, which the held 1 ms roll-out
    must reproduce (the bound's script reports the difference).
    """
    from ..evaluation.policies import evaluation_env_kwargs, make_actor, make_env
    from ..evaluation.rollout import episode_metrics, rollout

    env_id, kwargs = evaluation_env_kwargs(spec, valve)
    env = make_env(env_id, _objective_kwargs(kwargs, reward_energy), [condition])
    base = env.unwrapped
    native_iae = None
    if "agent_dt" in kwargs or spec.kind != "baseline":
        native = make_env(env_id, kwargs, [condition])  # the policy's own env: its actor checks the settings
        act = make_actor(spec, native)
        if check_native:
            native_iae = float(episode_metrics(rollout(native, act, condition, seed=0))["iae"])
        hold = int(native.unwrapped.control_steps_per_action)
        native.close()
    else:  # the baseline at 1 ms: its own env is this one but for the reward weights
        act = make_actor(spec, env)
        hold = 1
    mode = base.action_mode
    obs, info = env.reset(seed=0, options={"dtheta_deg": condition.dtheta_deg, "mass_kg": condition.mass_kg,
                                           "period_s": condition.period_s})
    T = episode_steps(condition)
    volts = np.empty((T, base.n_spools))
    kths = np.empty((T, 1))
    total = iae = work = e_in = 0.0
    zero_residual = True
    status = "ok"
    action = None
    k = 0
    while k < T:
        if k % hold == 0:
            action = np.asarray(act(obs, k == 0))
            zero_residual = zero_residual and not np.any(action)
        obs, reward, terminated, truncated, info = env.step(action)
        volts[k] = info["valve_command_v"]
        kths[k, 0] = info["kth"]
        total += float(reward)
        iae += info["step_iae_rad_s"]
        work += info["work_j"]
        e_in += info["energy_in_j"]
        k += 1
        if terminated:
            from ..envs.info import status_name

            status = status_name(info["status_code"])
            break
        if truncated:
            break
    env.close()
    if k < T:  # a failed episode: the rest of the sequence is never applied; hold the last command
        volts[k:] = volts[k - 1]
        kths[k:] = kths[k - 1]
    from ..metrics import efficiency

    default_law = str(kwargs.get("controller", "corrected")) == "corrected"
    is_schedule = default_law and (mode == "threshold" or (mode == "residual" and zero_residual))
    if is_schedule and float(kths.min()) < THRESHOLD_KTH_MIN - 1e-12:
        is_schedule = False  # below the threshold mode's range: a valve sequence only
    return Candidate(
        label=spec.label, source=source, episode_return=total, iae=float(iae),
        efficiency=efficiency(work, e_in) if e_in > 0 else None, valve=volts,
        kth=np.clip(kths, THRESHOLD_KTH_MIN, KTH_MAX) if is_schedule else None, native_iae=native_iae,
        info={"status": status, "action_mode": mode, "agent_dt_steps": hold},
    )


def baseline_sweep(valve: str, units: int, condition: Condition, kths: Sequence[float],
                   reward_energy: float = DEFAULT_REWARD_ENERGY) -> list[Candidate]:
    """The baseline at every k_th of ``kths`` (residual mode, zero action: the evaluation's baseline)."""
    from ..evaluation.policies import baseline_spec

    return [record_policy(baseline_spec(float(k), units=int(units)), valve, condition, reward_energy, "baseline")
            for k in kths]


# ---------------------------------------------------------------------------
# the optimizer


@dataclass(frozen=True)
class Restart:
    """One CMA-ES run: where it starts (``best``/``next`` candidate, or the ``incumbent``), sigma0, knot shift."""

    start: str = "best"
    sigma0: float = 0.05
    knot_shift: float = 0.0
    share: float = 1.0  # its share of the evaluation budget (normalized over the restarts)

    def __post_init__(self) -> None:
        if self.start not in ("best", "next", "incumbent"):
            raise BoundError(f"restart start must be 'best', 'next' or 'incumbent', got {self.start!r}")
        if not (isinstance(self.sigma0, (int, float)) and math.isfinite(self.sigma0) and self.sigma0 > 0):
            raise BoundError(f"sigma0 must be a finite number > 0, got {self.sigma0!r}")
        if not (isinstance(self.share, (int, float)) and math.isfinite(self.share) and self.share > 0):
            raise BoundError(f"restart share must be > 0, got {self.share!r}")


DEFAULT_RESTARTS = (
    Restart("best", 0.05, 0.0, 0.4),
    Restart("next", 0.05, 0.0, 0.2),
    Restart("incumbent", 0.02, 0.5, 0.4),
)


@dataclass(frozen=True)
class OptimizerConfig:
    """The CMA-ES budget and restarts of one bound."""

    evaluations: int = 1200
    knots: int = DEFAULT_KNOTS
    restarts: tuple[Restart, ...] = DEFAULT_RESTARTS
    popsize: int | None = None  # None: cma's default, 4 + 3 ln(dim)
    seed: int = 1
    residual_bound: float = 1.0  # |z| <= this (half ranges): the residual can span the whole range
    distinct_rms: float = 0.01  # a 'next' start differs from the best one by this RMS (half ranges) at least

    def __post_init__(self) -> None:
        if isinstance(self.evaluations, bool) or not isinstance(self.evaluations, int) or self.evaluations < 1:
            raise BoundError(f"evaluations must be an integer >= 1, got {self.evaluations!r}")
        if not self.restarts:
            raise BoundError("at least one restart is needed")


@dataclass
class BoundResult:
    """The best sequence found for one problem and how it was found."""

    problem: BoundProblem
    episode_return: float
    sequence: np.ndarray
    warm_start: str
    warm_start_return: float  # the warm start's replay through the bound's env
    best_candidate: str
    best_candidate_return: float  # its return as recorded by its own roll-out
    history: np.ndarray  # best return after each evaluation
    restarts: list[dict[str, Any]]
    wall_s: float

    @property
    def evaluations(self) -> int:
        return int(self.history.size)

    def best_at(self, fraction: float) -> float:
        """The best return within the first ``fraction`` of the evaluations."""
        i = max(1, int(math.ceil(fraction * self.evaluations)))
        return float(self.history[i - 1])


@dataclass
class _Incumbent:
    """The best sequence so far and its return."""

    ret: float = -math.inf
    seq: np.ndarray = field(default_factory=lambda: np.zeros((0, 1)))


def _rms(a: np.ndarray, b: np.ndarray, lo: float, hi: float) -> float:
    return float(np.sqrt(np.mean(((a - b) / (0.5 * (hi - lo))) ** 2)))


def optimize(problem: BoundProblem, candidates: Sequence[Candidate], config: OptimizerConfig | None = None,
             evaluator: SequenceEvaluator | None = None,
             progress: Callable[[str], None] | None = None) -> BoundResult:
    """The best sequence of ``problem``'s class found by CMA-ES restarts, warm-started from the best candidate.

    The candidates of the class (those with a sequence of it) are ranked by
    the return a warm start from them begins at (:meth:`Candidate.start_return`);
    the best is the warm start, evaluated first, so the result is never below
    its replay. Each :class:`Restart` takes its share
    of ``config.evaluations``; a run that CMA-ES stops early (flat fitness,
    tolerances) leaves its remainder to the next.
    """
    import cma

    config = config or OptimizerConfig()
    usable = [c for c in candidates if c.sequence(problem.klass) is not None]
    if not usable:
        raise BoundError(f"no candidate has a {problem.klass!r} sequence to warm-start from")
    # the best policy (a bound fed back as a warm start, source "bound", is not one)
    policies = [c for c in usable if c.source != "bound"] or usable
    best_candidate = max(policies, key=lambda c: c.episode_return)
    # ranked by where a warm start from them begins (their replay in the class's env; see record_policy)
    usable.sort(key=lambda c: -c.start_return(problem.klass))
    lo, hi = problem.limits
    started = time.perf_counter()
    own = evaluator is None
    ev = evaluator or SequenceEvaluator(problem)
    history: list[float] = []
    best = _Incumbent()

    def evaluate(seq: np.ndarray) -> float:
        r = ev.episode_return(seq, checked=True)
        if r > best.ret:
            best.ret, best.seq = r, seq.copy()
        history.append(best.ret)
        return r

    first = usable[0]
    warm_seq = problem.check_sequence(first.sequence(problem.klass))
    warm_return = evaluate(warm_seq)
    nxt = next((c for c in usable[1:] if _rms(problem.check_sequence(c.sequence(problem.klass)), warm_seq, lo, hi)
                >= config.distinct_rms), None)
    total_share = sum(r.share for r in config.restarts)
    runs: list[dict[str, Any]] = []
    carry = 0
    try:
        for i, rs in enumerate(config.restarts):
            budget = int(config.evaluations * rs.share / total_share) + carry
            if i == len(config.restarts) - 1:
                budget = config.evaluations - len(history)
            if rs.start == "next" and nxt is None:
                runs.append({"start": "next", "skipped": "no distinct next candidate", "evaluations": 0})
                carry = budget
                continue
            if rs.start == "best":
                warm, label = warm_seq, first.label
            elif rs.start == "next":
                assert nxt is not None
                warm, label = problem.check_sequence(nxt.sequence(problem.klass)), nxt.label
            else:
                warm, label = best.seq, "incumbent"
            param = KnotResidual(warm, lo, hi, config.knots, rs.knot_shift)
            used0 = len(history)
            if rs.start == "next":
                evaluate(warm)  # its own warm start, so the run records where it began
            opts = {"bounds": [-config.residual_bound, config.residual_bound], "seed": config.seed + 1000 * i,
                    "verbose": -9, "tolflatfitness": 20}
            if config.popsize:
                opts["popsize"] = int(config.popsize)
            es = cma.CMAEvolutionStrategy(np.zeros(param.dim), rs.sigma0, opts)
            run_best = -math.inf
            while not es.stop() and (len(history) - used0) + es.popsize <= budget:
                X = es.ask()
                f = []
                for z in X:
                    r = evaluate(param.sequence(np.asarray(z)))
                    run_best = max(run_best, r)
                    f.append(-r)
                es.tell(X, f)
            used = len(history) - used0
            stop = {k: (v if isinstance(v, (int, float, str)) else str(v)) for k, v in dict(es.stop()).items()}
            runs.append({"start": rs.start, "warm_start": label, "sigma0": rs.sigma0, "knot_shift": rs.knot_shift,
                         "evaluations": used, "best_return": run_best if math.isfinite(run_best) else None,
                         "best_so_far": best.ret, "stop": stop or {"budget": budget}, "popsize": es.popsize})
            carry = max(0, budget - used)
            if progress:
                progress(f"{problem.valve} n={problem.units} {problem.condition.label()} {problem.klass} restart {i} "
                         f"({rs.start}, sigma0 {rs.sigma0}): {used} evals, best {best.ret:.6g}")
    finally:
        if own:
            ev.close()
    return BoundResult(
        problem=problem, episode_return=float(best.ret), sequence=np.asarray(best.seq),
        warm_start=first.label, warm_start_return=warm_return, best_candidate=best_candidate.label,
        best_candidate_return=best_candidate.episode_return, history=np.asarray(history), restarts=runs,
        wall_s=time.perf_counter() - started,
    )


def record_sequence(problem: BoundProblem, sequence: Any, label: str, source: str = "bound") -> Candidate:
    """A sequence of ``problem``'s class run through its env, recorded as a candidate of both classes.

    How a k_th schedule (the ``"kth"`` bound) becomes a valve-command warm start.
    """
    from ..metrics import efficiency

    x = problem.check_sequence(sequence)
    actions = problem.actions(x)
    env = problem.make_env()
    c = problem.condition
    env.reset(seed=0, options={"dtheta_deg": c.dtheta_deg, "mass_kg": c.mass_kg, "period_s": c.period_s})
    base = env.unwrapped
    volts = np.empty((problem.steps, base.n_spools))
    kths = np.empty((problem.steps, 1))
    total = iae = work = e_in = 0.0
    k = 0
    for k, a in enumerate(actions, start=1):
        _obs, reward, terminated, truncated, info = env.step(a)
        volts[k - 1] = info["valve_command_v"]
        kths[k - 1, 0] = info["kth"]
        total += float(reward)
        iae += info["step_iae_rad_s"]
        work += info["work_j"]
        e_in += info["energy_in_j"]
        if terminated or truncated:
            break
    env.close()
    volts[k:] = volts[k - 1]
    kths[k:] = kths[k - 1]
    return Candidate(label=label, source=source, episode_return=total, iae=float(iae),
                     efficiency=efficiency(work, e_in) if e_in > 0 else None, valve=volts,
                     kth=np.clip(kths, THRESHOLD_KTH_MIN, KTH_MAX) if problem.klass == "kth" else None,
                     info={"action_mode": CLASS_ACTION_MODE[problem.klass], "agent_dt_steps": 1})

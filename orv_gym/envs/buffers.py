"""One owner for what the single and the batched environment share per step.

* :class:`StepBuffers`: every run-time array of one env (plant state, ledgers,
  solver scratch, per-episode parameter vectors, signals, noise draws) as
  named views into **one** float64 block, so that the compiled step takes a
  handful of arguments (``kernel.env_step(F, C, action, obs, m, k0)``) and the
  batched env stacks N such blocks into one 2-D array (row i is sub-env i's
  block; the sub-env's views are rebound to the row, nothing is copied per
  step). ``C`` holds what all envs of one configuration share (the field
  offsets, settings, observation bounds and preview times). Adding a buffer is
  one entry in :data:`FIELDS` (and its use in the kernel).
* :func:`check_actions`: validation of a single action or a batch of actions.
* :func:`step_info` / :func:`step_info_batch`: the ``info`` of one env (numpy
  scalars, into a per-episode template that holds the episode's constant
  entries, ``envs/info.py``) or the step entries of a batch (arrays); the
  same keys either way.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..controller import N_CTRL, N_CTRL_STATE_BASE
from ..integrate.fast import workspace_size
from ..model import layout as L
from . import kernel as K
from .info import STEP_KEYS


def field_sizes(n: int, ns: int, noise_rows: int) -> dict[str, int]:
    """Sizes of the per-env fields, in the order of ``kernel.FIELDS``."""
    N = L.state_size(n, ns)
    sizes = {
        "y": N, "quad": L.N_QUAD, "h_first": 1, "u": ns, "action_v": ns, "p_meas": n, "p_true": n,
        "sig": K.N_SIG + n + 2 * ns, "err": 3, "task": K.N_TASK, "noise": noise_rows * (n + 2),
        "ws": workspace_size(n, ns), "jac": N * N, "wrr": (n + 5) ** 2, "piv": n + 5, "wss": ns * 9,
        "p_plant": L.N_PARAMS, "p_model": L.N_PARAMS, "cp": N_CTRL, "cs": N_CTRL_STATE_BASE + 2 * ns,
        "scale": N + 1,
    }
    assert tuple(sizes) == K.FIELDS
    return sizes


class StepBuffers:
    """The float64 block of one env and the shared settings vector ``C`` (see the module docstring)."""

    def __init__(
        self, n: int, ns: int, noise_rows: int, *, mode: int, residual_scale: float, kth_min: float,
        dt: float, h_max: float, noise_on: bool, supply_scale: float, preview: np.ndarray,
        obs_lo: np.ndarray, obs_hi: np.ndarray, method: int = 0,
    ) -> None:
        self.n, self.ns = n, ns
        sizes = field_sizes(n, ns, noise_rows)
        starts = np.cumsum([0] + list(sizes.values()))
        self.offsets = {name: (int(starts[k]), int(starts[k + 1])) for k, name in enumerate(sizes)}
        self.size = int(starts[-1])
        self.block = np.zeros(self.size)
        P, M = len(preview), len(obs_lo)
        c = np.zeros(K.C_FIELDS + len(starts) + P + 2 * M)
        c[K.C_MODE] = mode
        c[K.C_RESIDUAL_SCALE] = residual_scale
        c[K.C_KTH_MIN] = kth_min
        c[K.C_DT] = dt
        c[K.C_H_MAX] = h_max
        c[K.C_NOISE_ON] = 1.0 if noise_on else 0.0
        c[K.C_SUPPLY_SCALE] = supply_scale
        c[K.C_N_PREVIEW] = P
        c[K.C_N_OBS] = M
        c[K.C_METHOD] = method
        c[K.C_FIELDS:K.C_FIELDS + len(starts)] = starts
        o = K.C_FIELDS + len(starts)
        c[o:o + P] = preview
        c[o + P:o + P + M] = obs_lo
        c[o + P + M:o + P + 2 * M] = obs_hi
        self.shared = c

    def views(self, block: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Named views into ``block`` (default: this env's own block); 2-D fields reshaped."""
        b = self.block if block is None else block
        if b.shape != (self.size,) or not b.flags.c_contiguous or b.dtype != np.float64:
            raise ValueError("block must be a contiguous float64 vector of this layout's size")
        out = {name: b[lo:hi] for name, (lo, hi) in self.offsets.items()}
        N = out["y"].shape[0]
        out["jac"] = out["jac"].reshape(N, N)
        out["wrr"] = out["wrr"].reshape(self.n + 5, self.n + 5)
        out["wss"] = out["wss"].reshape(self.ns, 9)
        return out


def check_actions(actions: Any, shape: tuple[int, ...], batched: bool = False) -> np.ndarray:
    """A real, finite action (or batch of actions, ``batched``) of ``shape`` as contiguous float64.

    A single env also takes a flat sequence of the right size.
    """
    if (not batched and type(actions) is np.ndarray and actions.shape == shape and actions.dtype.kind == "f"
            and actions.size <= 16):
        # the common case (a policy's float array of the right shape): one conversion, one finite check
        a = actions.astype(np.float64, copy=False)
        if math.isfinite(sum(a.tolist())) and a.flags.c_contiguous:
            return a
    what = "actions" if batched else "action"
    raw = np.asarray(actions)
    if raw.dtype.kind not in "biuf":
        raise ValueError(f"{what} must be a real number array, got dtype {raw.dtype}: {actions!r}")
    a = raw.astype(np.float64, copy=False)
    if a.shape != shape:
        if not batched and a.size == shape[0] and a.ndim <= 1:
            a = a.reshape(shape)
        else:
            raise ValueError(f"{what} must have shape {shape}, got shape {a.shape}: {actions!r}")
    # a finite sum means every entry is finite (NaN and inf propagate); only
    # a non-finite sum needs the element-wise check (it may be an overflow).
    # Small arrays: Python's sum over a list beats numpy's reduction machinery.
    if a.size <= 16:
        finite = math.isfinite(sum(a.ravel().tolist()))
    else:
        finite = math.isfinite(float(a.sum()))
    if not finite and not np.all(np.isfinite(a)):
        if batched:
            bad = sorted(set(np.nonzero(~np.isfinite(a))[0].tolist()))
            raise ValueError(f"actions must be finite (no NaN or inf); non-finite in sub-env(s) {bad}")
        raise ValueError(f"action must be finite (no NaN or inf), got {actions!r}")
    return a if a.flags.c_contiguous else np.ascontiguousarray(a)


# info key -> signal column, for the plain float entries
_FLOATS = (
    ("angle_rad", K.SIG_ANGLE), ("rate_rad_s", K.SIG_RATE), ("reference_rad", K.SIG_REFERENCE),
)
_FLOATS_2 = (
    ("kth", K.SIG_KTH), ("step_iae_rad_s", K.SIG_STEP_IAE), ("work_j", K.SIG_WORK),
    ("energy_in_j", K.SIG_E_IN), ("energy_supply_j", K.SIG_E_SUPPLY),
)
# np.int64 of the small counts (status, recruitment state, control periods of a step), made once: a lookup
# costs a quarter of np.int64(float), and numpy scalars are immutable, so the infos may share them
_INT64 = tuple(np.int64(i) for i in range(1025))


def info_template(episode: dict[str, Any]) -> dict[str, Any]:
    """What :func:`step_info` copies and fills: the step keys (placeholders), then ``episode``'s entries.

    Built once per episode; copying it and setting the step entries is cheaper than building a dict of
    the step entries and adding the episode's to it, and keeps the keys in the order of ``info.INFO_KEYS``.
    """
    return {**dict.fromkeys(STEP_KEYS), **episode}


def step_info(sig: np.ndarray, time_s: float, n: int, ns: int, template: dict[str, Any],
              signals: list[float] | None = None) -> dict[str, Any]:
    """One env's info: ``template`` (:func:`info_template`) with the step entries from its signal vector.

    Numpy scalars (np.float64; np.int64 for recruitment_state, control_steps and status_code;
    np.bool_ for priming) and float64 arrays of n, ns, ns entries. The kernel writes the step's
    status into the signals (0 after a reset), so status_code comes from there too. ``signals``:
    ``sig.tolist()``, if the caller has it.
    """
    b = K.N_SIG
    # one tolist() and np.float64 of each Python float: cheaper than indexing the array per key
    s = sig.tolist() if signals is None else signals
    tail = sig[b:b + n + 2 * ns].copy()  # one copy, three views of it
    f64 = np.float64
    steps = int(s[K.SIG_CONTROL_STEPS])
    info = template.copy()
    info["time_s"] = f64(time_s)
    info["angle_rad"] = f64(s[K.SIG_ANGLE])
    info["rate_rad_s"] = f64(s[K.SIG_RATE])
    info["reference_rad"] = f64(s[K.SIG_REFERENCE])
    info["error_rad"] = f64(s[K.SIG_REFERENCE] - s[K.SIG_ANGLE])
    info["supply_pressure_pa"] = f64(s[K.SIG_SUPPLY])
    info["muscle_pressures_pa"] = tail[:n]
    info["spool_m"] = tail[n:n + ns]
    info["valve_command_v"] = tail[n + ns:]
    info["recruitment_state"] = _INT64[int(s[K.SIG_RECRUITMENT])]
    info["priming"] = np.True_ if s[K.SIG_PRIMING] != 0.0 else np.False_
    info["kth"] = f64(s[K.SIG_KTH])
    info["step_iae_rad_s"] = f64(s[K.SIG_STEP_IAE])
    info["work_j"] = f64(s[K.SIG_WORK])
    info["energy_in_j"] = f64(s[K.SIG_E_IN])
    info["energy_supply_j"] = f64(s[K.SIG_E_SUPPLY])
    info["control_steps"] = _INT64[steps] if steps < len(_INT64) else np.int64(steps)
    info["status_code"] = _INT64[int(s[K.SIG_STATUS])]
    return info


def step_info_batch(sig: np.ndarray, times: list[float], n: int, ns: int) -> dict[str, np.ndarray]:
    """The step entries of a batch (``sig``: one row per env): arrays of :func:`step_info`'s dtypes, one row
    per env, keys in the order of ``info.STEP_KEYS``."""
    b = K.N_SIG
    info = {"time_s": np.asarray(times, dtype=np.float64)}
    for key, col in _FLOATS:
        info[key] = sig[:, col].copy()
    info["error_rad"] = sig[:, K.SIG_REFERENCE] - sig[:, K.SIG_ANGLE]
    info["supply_pressure_pa"] = sig[:, K.SIG_SUPPLY].copy()
    info["muscle_pressures_pa"] = sig[:, b:b + n].copy()
    info["spool_m"] = sig[:, b + n:b + n + ns].copy()
    info["valve_command_v"] = sig[:, b + n + ns:b + n + 2 * ns].copy()
    info["recruitment_state"] = sig[:, K.SIG_RECRUITMENT].astype(np.int64)
    info["priming"] = sig[:, K.SIG_PRIMING].astype(np.bool_)
    for key, col in _FLOATS_2:
        info[key] = sig[:, col].copy()
    info["control_steps"] = sig[:, K.SIG_CONTROL_STEPS].astype(np.int64)
    info["status_code"] = sig[:, K.SIG_STATUS].astype(np.int64)
    return info

"""Compiled inner loop of the environments: control steps, measurements, observation.

One call of :func:`run_agent_step` advances the plant by one agent period
(``m`` control periods), running the baseline controller underneath when the
action mode needs it, and fills the observation and the per-step signals. It
exists so that the Python side of ``env.step`` is a handful of array
operations, whatever ``m`` is.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any, NamedTuple

from numba import njit

from ..compiled import compiled
from ..controller import C_KTH, C_SKIP_FROM, C_SKIP_UNIT, C_U_MAX, C_U_MIN, baseline_command, required_pressure
from ..integrate.fast import METHODS, advance_method
from ..model import layout as L
from ..model.plain import plain
from ..model.system import muscle_pressures
from ..reference import half_cosine

MODE_DIRECT = 0
MODE_RESIDUAL = 1
MODE_THRESHOLD = 2

# per-step signal vector ("sig"), read by the Python side into ``info``
SIG_ANGLE = 0
SIG_REFERENCE = 1
SIG_SUPPLY = 2
SIG_STEP_IAE = 3
SIG_WORK = 4
SIG_E_IN = 5
SIG_E_SUPPLY = 6
SIG_STATUS = 7
SIG_RECRUITMENT = 8
SIG_PRIMING = 9
SIG_TIME = 10
SIG_ABS_ERROR = 11
SIG_KTH = 12
SIG_CONTROL_STEPS = 13
SIG_RATE = 14
N_SIG = 15
# followed by n muscle pressures, ns spool positions, ns valve commands

# task vector ("task")
T_INITIAL = 0
T_RISE = 1
T_PERIOD = 2
T_DURATION = 3
T_MASS = 4
N_TASK = 5

# per-env float64 block (envs/buffers.StepBuffers): its fields, in order
FIELDS = (
    "y", "quad", "h_first", "u", "action_v", "p_meas", "p_true", "sig", "err", "task", "noise",
    "ws", "jac", "wrr", "piv", "wss", "p_plant", "p_model", "cp", "cs", "scale",
)
(F_Y, F_QUAD, F_H_FIRST, F_U, F_ACTION_V, F_P_MEAS, F_P_TRUE, F_SIG, F_ERR, F_TASK, F_NOISE,
 F_WS, F_JAC, F_WRR, F_PIV, F_WSS, F_P_PLANT, F_P_MODEL, F_CP, F_CS, F_SCALE) = range(len(FIELDS))

# shared settings vector ("C"): scalars, then the field offsets (len(FIELDS) + 1),
# the preview times, the observation's lower and upper bounds
C_MODE = 0
C_RESIDUAL_SCALE = 1
C_KTH_MIN = 2
C_DT = 3
C_H_MAX = 4
C_NOISE_ON = 5
C_SUPPLY_SCALE = 6
C_N_PREVIEW = 7
C_N_OBS = 8
C_METHOD = 9  # the fast path's loop, a fast.METHOD_* code (the entry points of ``KERNELS`` fix it at compile time)
C_FIELDS = 10

# observation scales
ANGLE_SCALE = math.pi / 4.0  # rad
RATE_SCALE = 2.5  # rad/s, the grid's fastest reference rate
ERROR_SCALE = 0.1  # rad
INTEGRAL_SCALE = 0.01  # rad s
PREVIEW_SCALE = 0.1  # rad
PERIOD_SCALE = 0.5  # s
MASS_SCALE = 2.2  # kg


@compiled
def baseline_flags(t, supply_p, cp, p):
    """The baseline's (recruitment state k, priming flag) at time t, from the reference alone.

    What the feedforward would use; reported in every action mode.
    """
    n = int(p[L.P_N_UNITS])
    if cp[C_SKIP_UNIT] >= 0.0 and t >= cp[C_SKIP_FROM]:
        n -= 1  # the MVS baseline has taken a failed unit out of its order
    ps = max(supply_p, 1.0e3)
    p_req, _ = required_pressure(t, cp, p)
    k = 1
    while k < n and p_req >= k * ps:
        k += 1
    kth = cp[C_KTH]
    priming = 1 if (k < n and kth < 1.0 and p_req >= (k - 1 + kth) * ps) else 0
    return k, priming


@compiled
def apply_due_faults(t, p):
    """Start a pending muscle leak / payload step whose time has come (they live in the plant vector)."""
    if t >= p[L.P_FAULT_ONSET] - 1e-12:
        p[L.P_LEAK0 + int(p[L.P_FAULT_UNIT])] = p[L.P_FAULT_COEFF]
        p[L.P_FAULT_ONSET] = math.inf
    if t >= p[L.P_PAYLOAD_TIME] - 1e-12:
        p[L.P_GRAV_AMP] = p[L.P_PAYLOAD_GRAV]
        p[L.P_INERTIA] = p[L.P_PAYLOAD_INERTIA]
        p[L.P_PAYLOAD_TIME] = math.inf


@compiled
def measure(y, p_plant, pressures, noise, j, noise_on):
    """Sensor readings (angle, supply pressure, muscle pressures) with the j-th noise draw."""
    n = pressures.shape[0]
    supply = muscle_pressures(y, p_plant, pressures)
    angle = y[0]
    if noise_on:
        stride = n + 2
        angle += noise[j * stride]
        supply += noise[j * stride + 1]
        for i in range(n):
            pressures[i] = max(pressures[i] + noise[j * stride + 2 + i], 0.0)
    return angle, supply


@compiled
def scale_action(action, mode, cp, residual_scale, kth_min, action_v):
    """Agent action in [-1, 1] (clipped here) -> valve volts, volt offsets, or k_th (returned)."""
    lo = cp[C_U_MIN]
    hi = cp[C_U_MAX]
    kth = cp[C_KTH]
    for s in range(action.shape[0]):
        a = min(max(action[s], -1.0), 1.0)
        if mode == MODE_DIRECT:
            action_v[s] = lo + 0.5 * (a + 1.0) * (hi - lo)
        elif mode == MODE_RESIDUAL:
            action_v[s] = residual_scale * a
        else:
            kth = kth_min + 0.5 * (a + 1.0) * (1.0 - kth_min)
    return kth


# one slice: inlined, not compiled once per field index (a literal); it returns a view, so it keeps numba's
# reference counting for a call from Python (orv_gym/compiled.py)
@njit(cache=True, inline="always")
def _field(F, C, k):
    """Field k of the per-env block F (1-D view)."""
    return F[int(C[C_FIELDS + k]):int(C[C_FIELDS + k + 1])]


@compiled
def env_step(F, C, action, obs, m, k0, method):
    """One ``env.step`` on the env's block ``F`` with the shared settings ``C`` (envs/buffers.py).

    Scales the action, runs :func:`run_agent_step` for ``m`` control periods
    from control instant ``k0`` with the fast-path loop ``method`` (a
    ``fast.METHOD_*`` code) and builds the observation into ``obs`` (float32;
    left untouched when the state is no longer finite). Returns the status.
    Called through :data:`KERNELS`, whose entry points pass ``method`` as a
    compile-time constant: one compiled ``env_step`` per loop, shared by the
    single env's and the batched entry points (not inlined into each).
    """
    y = _field(F, C, F_Y)
    N = y.shape[0]
    p_plant = _field(F, C, F_P_PLANT)
    n = int(p_plant[L.P_N_UNITS])
    ns = 1 if int(p_plant[L.P_VALVE_TYPE]) == L.VALVE_ORV else n
    mode = int(C[C_MODE])
    noise_on = C[C_NOISE_ON] != 0.0
    cp = _field(F, C, F_CP)
    action_v = _field(F, C, F_ACTION_V)
    noise = _field(F, C, F_NOISE)
    p_meas = _field(F, C, F_P_MEAS)
    err = _field(F, C, F_ERR)
    task = _field(F, C, F_TASK)
    p_model = _field(F, C, F_P_MODEL)
    dt = C[C_DT]
    kth = scale_action(action, mode, cp, C[C_RESIDUAL_SCALE], C[C_KTH_MIN], action_v)
    status = run_agent_step(
        y, _field(F, C, F_QUAD), action_v, mode, kth, m, k0, dt, task, p_plant, p_model, cp,
        _field(F, C, F_CS), _field(F, C, F_SCALE), _field(F, C, F_H_FIRST), C[C_H_MAX], _field(F, C, F_WS),
        _field(F, C, F_JAC).reshape((N, N)), _field(F, C, F_WRR).reshape((n + 5, n + 5)), _field(F, C, F_PIV),
        _field(F, C, F_WSS).reshape((ns, 9)), noise, noise_on, p_meas, _field(F, C, F_P_TRUE),
        _field(F, C, F_U), _field(F, C, F_SIG), err, method,
    )
    if status < 2:
        sig = _field(F, C, F_SIG)
        k_end = k0 + int(sig[SIG_CONTROL_STEPS])
        stride = n + 2
        o = C_FIELDS + len(FIELDS) + 1
        P = int(C[C_N_PREVIEW])
        M = int(C[C_N_OBS])
        build_observation(
            y, k_end * dt, task, err, C[o:o + P], p_plant, p_model, cp, noise[m * stride:], noise_on,
            p_meas, obs, C[o + P:o + P + M], C[o + P + M:o + P + 2 * M], C[C_SUPPLY_SCALE],
        )
    return status


@compiled
def observe(F, C, t, obs):
    """The observation at control time t from the block's current state (reset uses it)."""
    o = C_FIELDS + len(FIELDS) + 1
    P = int(C[C_N_PREVIEW])
    M = int(C[C_N_OBS])
    build_observation(
        _field(F, C, F_Y), t, _field(F, C, F_TASK), _field(F, C, F_ERR), C[o:o + P], _field(F, C, F_P_PLANT),
        _field(F, C, F_P_MODEL), _field(F, C, F_CP), _field(F, C, F_NOISE), C[C_NOISE_ON] != 0.0,
        _field(F, C, F_P_MEAS), obs, C[o + P:o + P + M], C[o + P + M:o + P + 2 * M], C[C_SUPPLY_SCALE],
    )


class StepKernels(NamedTuple):
    """The entry points of one fast-path loop: one env, a batch in turn, a batch split over threads."""

    env_step: Any
    step_batch: Any
    step_batch_parallel: Any


def _step_kernels(method: int) -> StepKernels:
    """Entry points that run the loop ``method`` (a ``fast.METHOD_*`` code) and compile only that loop.

    ``method`` is a constant of each closure, so numba types it as a literal:
    :func:`~orv_gym.integrate.fast.advance_method`'s branches for the other
    loops are pruned before they are compiled (a third of the cold start
    each), and numba's cache keeps each closure apart (its index key hashes
    the closure's constants). Both closures call the one compiled
    :func:`env_step` of the loop. They release the GIL (``nogil``), which is
    what the threaded batch (:func:`_threaded`) runs on.
    """

    @compiled(nogil=True)
    def env_step_for(F, C, action, obs, m, k0):
        return env_step(F, C, action, obs, m, k0, method)

    @compiled(nogil=True)
    def step_batch_for(active, F, C, actions, obs, m, k0, status):
        # env_step for every active sub-env (row i of F, actions, obs, m, k0, status), one after another
        for i in range(F.shape[0]):
            if active[i]:
                status[i] = env_step(F[i], C, actions[i], obs[i], m[i], k0[i], method)

    return StepKernels(env_step_for, step_batch_for, _threaded(step_batch_for))


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


# the batch's threads: one per core this process may use, the calling thread among them
THREADS = _cores()
_pool: dict[int, ThreadPoolExecutor] = {}  # by process id: a pool's threads do not survive a fork


def _threaded(step_batch_for: Callable[..., None]) -> Callable[..., None]:
    """The serial batch kernel run on ``THREADS`` contiguous blocks of rows at once (numba releases the GIL).

    Rows are independent and each runs the same compiled env step, so the
    results equal the serial kernel's bit for bit. Row blocks of the stacked
    C-contiguous arrays are C-contiguous themselves: the same compiled kernel
    serves them (a ``numba.prange`` kernel, which this replaces, was a second,
    costly compile of the whole env step).
    """

    def step_batch_threaded(active, F, C, actions, obs, m, k0, status) -> None:
        rows = F.shape[0]
        blocks = min(THREADS, rows)
        if blocks < 2:
            step_batch_for(active, F, C, actions, obs, m, k0, status)
            return
        pool = _pool.get(os.getpid())
        if pool is None:
            _pool.clear()
            pool = _pool[os.getpid()] = ThreadPoolExecutor(max_workers=THREADS - 1, thread_name_prefix="orv_gym_batch")
        edges = [rows * b // blocks for b in range(blocks + 1)]
        futures = [
            pool.submit(step_batch_for, active[lo:hi], F[lo:hi], C, actions[lo:hi], obs[lo:hi], m[lo:hi],
                            k0[lo:hi], status[lo:hi])
            for lo, hi in zip(edges[1:-1], edges[2:])
        ]
        hi = edges[1]
        step_batch_for(active[:hi], F[:hi], C, actions[:hi], obs[:hi], m[:hi], k0[:hi], status[:hi])
        for future in futures:
            future.result()

    return step_batch_threaded


# the entry points by fast.METHOD_* code (compiled on first use, each loop on its own)
KERNELS = tuple(_step_kernels(code) for code in range(len(METHODS)))


@compiled(inline="always")
def run_agent_step(
    y, quad, action_v, mode, kth_action, m, k0, dt, task,
    p_plant, p_model, cp, cs, scale, h_first, h_max, ws, jac, wrr, piv, wss,
    noise, noise_on, pressures_meas, pressures_true, u, sig, err_state, method,
):
    """Advance ``m`` control periods from control instant ``k0``; fill ``sig``.

    ``action_v``: valve voltages (direct mode) or voltage offsets (residual
    mode); ``kth_action``: the threshold in threshold mode. ``err_state`` holds
    [integral of the error, |error| and error at the last instant]. Returns the
    worst model status (0 ok, 1 muscle strain out of range, 2 non-finite).
    """
    n = int(p_plant[L.P_N_UNITS])
    ns = u.shape[0]
    lo = cp[C_U_MIN]
    hi = cp[C_U_MAX]
    status = 0
    step_iae = 0.0
    q0_work = quad[L.QD_WORK]
    q0_ein = quad[L.QD_E_IN]
    q0_esup = quad[L.QD_E_SUPPLY]
    k_state = 1
    priming = 0
    steps_done = 0
    if mode == MODE_THRESHOLD:
        cp[C_KTH] = kth_action
    for j in range(m):
        t = (k0 + j) * dt
        apply_due_faults(t, p_plant)
        angle_m, supply_m = measure(y, p_plant, pressures_meas, noise, j, noise_on)
        if mode == MODE_DIRECT:
            for s in range(ns):
                u[s] = action_v[s]
            k_state, priming = baseline_flags(t, supply_m, cp, p_model)
        else:
            k_state, priming = baseline_command(t, angle_m, supply_m, pressures_meas, cp, p_model, cs, u)
            if mode == MODE_RESIDUAL:
                for s in range(ns):
                    u[s] = min(max(u[s] + action_v[s], lo), hi)
        st, _ = advance_method(method, y, quad, u, dt, h_max, h_first, p_plant, scale, ws, jac, wrr, piv, wss)
        steps_done += 1
        if st > status:
            status = st
        if st >= 2:
            break  # non-finite state: keep the last finite error signals
        ref, _, _ = half_cosine(t + dt, task[T_INITIAL], task[T_RISE], task[T_PERIOD])
        err = ref - y[0]
        # trapezoids on the control grid, as orv_gym.metrics does
        step_iae += 0.5 * (err_state[1] + abs(err)) * dt
        err_state[0] += 0.5 * (err_state[2] + err) * dt
        err_state[1] = abs(err)
        err_state[2] = err
        if st != 0:
            break
    t_end = (k0 + steps_done) * dt
    ref, ref_rate, _ = half_cosine(t_end, task[T_INITIAL], task[T_RISE], task[T_PERIOD])
    supply_true = muscle_pressures(y, p_plant, pressures_true)
    # reported with the state at t_end, as orv_gym.simulation samples it
    k_state, priming = baseline_flags(t_end, supply_true, cp, p_model)
    sig[SIG_ANGLE] = y[0]
    sig[SIG_RATE] = y[1]
    sig[SIG_REFERENCE] = ref
    sig[SIG_SUPPLY] = supply_true
    sig[SIG_STEP_IAE] = step_iae
    sig[SIG_WORK] = quad[L.QD_WORK] - q0_work
    sig[SIG_E_IN] = quad[L.QD_E_IN] - q0_ein
    sig[SIG_E_SUPPLY] = quad[L.QD_E_SUPPLY] - q0_esup
    sig[SIG_STATUS] = status
    sig[SIG_RECRUITMENT] = k_state
    sig[SIG_PRIMING] = priming
    sig[SIG_TIME] = t_end
    sig[SIG_ABS_ERROR] = err_state[1]
    sig[SIG_KTH] = cp[2]
    sig[SIG_CONTROL_STEPS] = steps_done
    for i in range(n):
        sig[N_SIG + i] = pressures_true[i]
    for s in range(ns):
        sig[N_SIG + n + s] = y[2 + n + s]
        sig[N_SIG + n + ns + s] = u[s]
    return status


@compiled
def build_observation(
    y, t, task, err_state, preview, p_plant, p_model, cp, noise, noise_on, pressures, obs, lo, hi, supply_scale,
):
    """The observation at control time t (see the env docstring for the layout)."""
    n = int(p_plant[L.P_N_UNITS])
    ns = 1 if int(p_plant[L.P_VALVE_TYPE]) == L.VALVE_ORV else n
    angle, supply = measure(y, p_plant, pressures, noise, plain(0), noise_on)  # the same measure as the step's
    ref, ref_rate, _ = half_cosine(t, task[T_INITIAL], task[T_RISE], task[T_PERIOD])
    rate = y[1]
    i = 0
    obs[i] = ref / ANGLE_SCALE
    obs[i + 1] = ref_rate / RATE_SCALE
    obs[i + 2] = angle / ANGLE_SCALE
    obs[i + 3] = rate / RATE_SCALE
    obs[i + 4] = (ref - angle) / ERROR_SCALE
    obs[i + 5] = err_state[0] / INTEGRAL_SCALE
    i += 6
    for k in range(preview.shape[0]):
        future, _, _ = half_cosine(t + preview[k], task[T_INITIAL], task[T_RISE], task[T_PERIOD])
        obs[i] = (future - ref) / PREVIEW_SCALE
        i += 1
    obs[i] = task[T_INITIAL] / ANGLE_SCALE
    obs[i + 1] = task[T_RISE] / ANGLE_SCALE
    obs[i + 2] = task[T_PERIOD] / PERIOD_SCALE
    obs[i + 3] = task[T_MASS] / MASS_SCALE
    i += 4
    obs[i] = supply / supply_scale
    i += 1
    for k in range(n):
        obs[i] = pressures[k] / supply_scale
        i += 1
    x_max = p_plant[L.P_XMAX]
    for s in range(ns):
        obs[i] = y[2 + n + s] / x_max
        i += 1
    k_state, priming = baseline_flags(t, supply, cp, p_model)
    obs[i] = k_state / n
    obs[i + 1] = priming
    obs[i + 2] = t / task[T_PERIOD]  # the reference's phase: 1 at its end, > 1 in the hold
    i += 3
    for k in range(i):
        v = obs[k]
        if not (v >= lo[k]):  # also maps NaN to the lower bound
            obs[k] = lo[k]
        elif v > hi[k]:
            obs[k] = hi[k]


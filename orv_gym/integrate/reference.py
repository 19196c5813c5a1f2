"""Reference path: scipy ``solve_ivp`` (Radau) at tight tolerance on the same right-hand side.

Each control period is integrated with the inputs held. The mechanical stops
are the only hybrid modes (see :mod:`orv_gym.model.system`): a contact is a
terminal event, after which the coordinate is projected onto the stop with its
velocity removed, exactly as in the fast path; while a coordinate is pinned
the contact event is replaced by a release event on the sign of its
unconstrained acceleration.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from ..model import layout as L
from ..model.system import evaluate, stop_accelerations, work_size


def _default_atol(n_units: int, n_spools: int) -> np.ndarray:
    sl = L.state_slices(n_units, n_spools)
    N = L.state_size(n_units, n_spools)
    atol = np.empty(N + L.N_QUAD)
    atol[sl["angle"]] = 1e-10
    atol[sl["rate"]] = 1e-8
    atol[sl["fluid_volume"]] = 1e-16
    atol[sl["spool"]] = 1e-11
    atol[sl["spool_velocity"]] = 1e-8
    atol[sl["hysteresis"]] = 1e-8
    atol[sl["gas_volume"]] = 1e-14
    atol[sl["pump_speed"]] = 1e-7
    atol[sl["motor_current"]] = 1e-8
    atol[N:] = 1e-12
    atol[N + L.QD_WORK] = atol[N + L.QD_E_IN] = atol[N + L.QD_E_SUPPLY] = atol[N + L.QD_E_DAMP] = 1e-9
    atol[N + L.QD_V_SUPPLY:N + L.QD_V_RELIEF + 1] = 1e-15
    return atol


class ReferenceIntegrator:
    """Tight-tolerance Radau integration of the same model, one control period at a time."""

    def __init__(self, packed_params: np.ndarray, rtol: float = 1e-9, method: str = "Radau") -> None:
        self.params = packed_params
        self.rtol = rtol
        self.method = method
        self.n = int(packed_params[L.P_N_UNITS])
        self.ns = 1 if int(packed_params[L.P_VALVE_TYPE]) == L.VALVE_ORV else self.n
        self.N = L.state_size(self.n, self.ns)
        self.atol = _default_atol(self.n, self.ns)
        self._dy = np.zeros(self.N)
        self._qr = np.zeros(L.N_QUAD)
        self._jac = np.zeros((self.N, self.N))
        self._work = np.zeros(work_size(self.n))
        self._acc = np.zeros(self.ns + 1)
        self.rhs_calls = 0

    def _fun(self, u):
        def fun(_t, z):
            self.rhs_calls += 1
            evaluate(z[: self.N], u, self.params, self._dy, self._qr, self._jac, False, 0.0, self._work)
            return np.concatenate((self._dy, self._qr))

        def jac(_t, z):
            evaluate(z[: self.N], u, self.params, self._dy, self._qr, self._jac, True, 0.0, self._work)
            full = np.zeros((self.N + L.N_QUAD, self.N + L.N_QUAD))
            full[: self.N, : self.N] = self._jac
            return full

        return fun, jac

    def _events(self, z, u):
        """Contact events for free coordinates, release events for pinned ones."""
        p = self.params
        n, ns = self.n, self.ns
        i_s, i_sv = L.Y_FLUID0 + n, L.Y_FLUID0 + n + ns
        s_min, s_max = p[L.P_S_MIN], p[L.P_S_MAX]
        events, kinds = [], []
        stop_accelerations(z[: self.N], u, p, self._acc)
        dynamic = int(p[L.P_SPOOL_MODE]) == L.SPOOL_DYNAMIC
        for j in range(ns):
            s, sv, acc = z[i_s + j], z[i_sv + j], self._acc[j]
            pinned_hi = s >= s_max and sv >= 0.0 and acc >= 0.0
            pinned_lo = s <= s_min and sv <= 0.0 and acc <= 0.0
            if (pinned_hi or pinned_lo) and not dynamic:
                continue  # a prescribed spool stays at its end stop
            if pinned_hi or pinned_lo:
                # release once the spool is pulled off the stop by a margin, so
                # that a spool resting on its stop with zero net force stays put
                margin = 1e-9 * p[L.P_XMAX] * p[L.P_WV] ** 2
                margin = margin if pinned_hi else -margin

                def release(_t, zz, j=j, margin=margin):
                    stop_accelerations(zz[: self.N], u, p, self._acc)
                    return self._acc[j] + margin
                release.terminal = True
                release.direction = -1.0 if pinned_hi else 1.0
                events.append(release)
                kinds.append(("release", j))
            else:
                def hit_hi(_t, zz, j=j):
                    return zz[i_s + j] - s_max
                hit_hi.terminal = True
                hit_hi.direction = 1.0
                def hit_lo(_t, zz, j=j):
                    return zz[i_s + j] - s_min
                hit_lo.terminal = True
                hit_lo.direction = -1.0
                events += [hit_hi, hit_lo]
                kinds += [("spool_hi", j), ("spool_lo", j)]
        if int(p[L.P_PLANT]) == L.PLANT_HANGING:
            if z[0] <= 0.0 and z[1] <= 0.0 and self._acc[ns] <= 0.0:
                def lift(_t, zz):
                    stop_accelerations(zz[: self.N], u, p, self._acc)
                    return self._acc[ns]
                lift.terminal = True
                lift.direction = 1.0
                events.append(lift)
                kinds.append(("release", ns))
            else:
                def land(_t, zz):
                    return zz[0]
                land.terminal = True
                land.direction = -1.0
                events.append(land)
                kinds.append(("load_lo", ns))
        return events, kinds

    def advance(self, y: np.ndarray, quad: np.ndarray, u: np.ndarray, dt: float) -> int:
        """Advance ``y`` and ``quad`` in place by ``dt``; returns the model status at the end."""
        u = np.ascontiguousarray(u, dtype=float)
        fun, jac = self._fun(u)
        z = np.concatenate((y, quad))
        t, t_end = 0.0, dt
        n, ns = self.n, self.ns
        i_s, i_sv = L.Y_FLUID0 + n, L.Y_FLUID0 + n + ns
        for _ in range(10000):
            if t_end - t <= 1e-15:
                break
            events, kinds = self._events(z, u)
            sol = solve_ivp(
                fun, (t, t_end), z, method=self.method, jac=jac, rtol=self.rtol, atol=self.atol,
                events=events or None, first_step=min(1e-6, t_end - t),
            )
            if not sol.success and sol.status != 1:
                raise RuntimeError(f"reference solver failed: {sol.message}")
            z = sol.y[:, -1].copy()
            t = sol.t[-1]
            if sol.status == 1:
                for (kind, j), hits in zip(kinds, sol.t_events):
                    if len(hits) == 0:
                        continue
                    if kind == "spool_hi":
                        z[i_s + j] = self.params[L.P_S_MAX]
                        z[i_sv + j] = min(z[i_sv + j], 0.0)
                    elif kind == "spool_lo":
                        z[i_s + j] = self.params[L.P_S_MIN]
                        z[i_sv + j] = max(z[i_sv + j], 0.0)
                    elif kind == "load_lo":
                        z[0] = 0.0
                        z[1] = max(z[1], 0.0)
        else:
            raise RuntimeError("reference solver: too many events in one control period")
        y[:] = z[: self.N]
        quad[:] = z[self.N:]
        status = evaluate(y, u, self.params, self._dy, self._qr, self._jac, False, 0.0, self._work)
        if not np.all(np.isfinite(y)):
            return L.STATUS_NON_FINITE
        return status

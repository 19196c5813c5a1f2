"""One roll-out of a policy through an environment, and the study's metrics of it.

Every policy is scored by this same loop (:func:`rollout`) and the same
metric code (:func:`episode_metrics`, built on :mod:`orv_gym.metrics`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import metrics
from ..envs.info import status_name
from ..result_rows import mean_of
from .actors import Actor
from .conditions import Condition


@dataclass
class Episode:
    """The sampled series of one roll-out (agent-step instants) and the exact ledgers."""

    time: np.ndarray
    reference: np.ndarray
    angle: np.ndarray
    recruitment: np.ndarray  # aligned with ``time`` (see rollout)
    muscle_pressures: np.ndarray  # (T, n)
    valve_command: np.ndarray  # (T, n_spools): the valve input(s) (V) of each sample's step, baseline + agent
    iae: float  # sum of the env's per-step trapezoids: exact on the control grid
    work_j: float
    energy_in_j: float
    energy_supply_j: float  # the reward's energy term's energy over [0, T]
    episode_return: float  # the env's own return: the sum of its rewards over the episode
    status: str
    period_s: float


def rollout(env, act: Actor, condition: Condition, seed: int) -> Episode:
    """One deterministic episode on ``condition``, recorded until the end of the rise.

    Per sample (reset, then every agent step): ``time_s``, ``reference_rad``,
    ``angle_rad``, ``muscle_pressures_pa`` from the info, and the baseline's
    recruitment state at that instant from the observation (its ``k / units``
    entry, ``obs_layout.recruitment``). The info's ``recruitment_state`` is
    the state of the step's last control instant, one control period before
    the sample it comes with; the observation's is the sample's own, so the
    series is the one :func:`orv_gym.simulation.simulate_arm` records, for any
    ``agent_dt``. IAE, work and E_in are the sums of the env's exact per-step
    values over [0, T].
    """
    base = env.unwrapped
    obs, info = env.reset(seed=seed, options={
        "dtheta_deg": condition.dtheta_deg, "mass_kg": condition.mass_kg, "period_s": condition.period_s,
    })
    period = condition.period_s
    t = [info["time_s"]]
    ref = [info["reference_rad"]]
    ang = [info["angle_rad"]]
    n_units = base.n_units
    i_rec = base.obs_layout.recruitment  # the observation's k / units entry

    def recruitment_from(o: np.ndarray) -> int:
        return int(round(float(o[i_rec]) * n_units))

    rec = [recruitment_from(obs)]
    pres = [np.asarray(info["muscle_pressures_pa"], dtype=float)]
    command = [np.asarray(info["valve_command_v"], dtype=float)]
    iae = work = e_in = e_supply = episode_return = 0.0
    status = "ok"
    first = True
    while True:
        action = act(obs, first)
        first = False
        t_start = t[-1]
        obs, reward, terminated, truncated, info = env.step(action)
        episode_return += float(reward)
        if t_start < period - 1e-9:  # the study's window [0, T]
            iae += info["step_iae_rad_s"]
            work += info["work_j"]
            e_in += info["energy_in_j"]
            e_supply += info["energy_supply_j"]
        t.append(info["time_s"])
        ref.append(info["reference_rad"])
        ang.append(info["angle_rad"])
        rec.append(recruitment_from(obs))
        pres.append(np.asarray(info["muscle_pressures_pa"], dtype=float))
        command.append(np.asarray(info["valve_command_v"], dtype=float))
        if terminated:
            status = status_name(info["status_code"])
            break
        if truncated or info["time_s"] >= period - 1e-9:
            break
    recruitment = np.asarray(rec, dtype=np.int64)
    return Episode(
        time=np.asarray(t, dtype=float), reference=np.asarray(ref, dtype=float), angle=np.asarray(ang, dtype=float),
        recruitment=recruitment, muscle_pressures=np.vstack(pres), valve_command=np.vstack(command),
        iae=float(iae), work_j=float(work),
        energy_in_j=float(e_in), energy_supply_j=float(e_supply), episode_return=float(episode_return),
        status=status, period_s=period,
    )


def episode_metrics(ep: Episode) -> dict[str, Any]:
    """The study's metrics of one episode: orv_gym.metrics on the sampled series, IAE and energies exact."""
    t_end = min(ep.period_s, float(ep.time[-1]))
    m = metrics.tracking_metrics(ep.time, ep.reference, ep.angle, ep.recruitment, ep.work_j, ep.energy_in_j, t_end)
    m["iae"] = ep.iae
    m["episode_return"] = ep.episode_return
    m["energy_supply_j"] = ep.energy_supply_j
    m.update(metrics.recruitment_metrics(ep.time, ep.reference, ep.angle, ep.recruitment, ep.muscle_pressures, t_end))
    m["status"] = ep.status
    return m


def average_metrics(per_episode: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Episode metrics averaged (None-valued entries left out); recruitment angles of the first episode."""
    first = per_episode[0]
    iaes = [m["iae"] for m in per_episode]
    statuses = sorted({m["status"] for m in per_episode})
    firsts = [m["recruit_angles_deg"][0] if m["recruit_angles_deg"] else None for m in per_episode]
    return {
        "episodes": len(per_episode),
        "iae": float(np.mean(iaes)),
        "iae_std": float(np.std(iaes)),
        "efficiency": mean_of(m["efficiency"] for m in per_episode),
        "dip_deg": mean_of(m["dip_deg"] for m in per_episode),
        "recruit_angle_deg": mean_of(firsts),
        "recruit_angles_deg": list(first["recruit_angles_deg"]),
        "max_abs_error_deg": mean_of(m["max_abs_error_deg"] for m in per_episode),
        "max_lag_deg": mean_of(m["max_lag_deg"] for m in per_episode),
        "tracking_failed": sum(bool(m["tracking_failed"]) for m in per_episode),
        "final_error_deg": mean_of(m["final_error_deg"] for m in per_episode),
        "dwell_s": mean_of(m["dwell_s"] for m in per_episode),
        "reslack_count": mean_of(m["reslack_count"] for m in per_episode),
        "late_error_deg": mean_of(m["late_error_deg"] for m in per_episode),
        "work_j": mean_of(m["work_j"] for m in per_episode),
        "energy_in_j": mean_of(m["energy_in_j"] for m in per_episode),
        "energy_supply_j": mean_of(m["energy_supply_j"] for m in per_episode),
        "episode_return": float(np.mean([m["episode_return"] for m in per_episode])),
        "status": "ok" if statuses == ["ok"] else ";".join(s for s in statuses if s != "ok"),
    }

"""Why the dwell does not shorten with Q_N as the study reports: the evidence (docs/model.md, section 11).

    python benchmarks/qn_dwell.py      # -> benchmarks/results/qn_dwell.json

Reference case (20 deg, 2.2 kg, 0.5 s, k_th = 1), both valves, both controller
laws, Q_N over the study's sweep. Per run: the recruitment angle, the dwell
(recruitment to the recruited muscle taut), the recruited muscle's slack
volume at the recruitment instant (the fluid it must take before it gives
force: V(x_b) - m_2), the mean fill rate over the dwell (slack volume /
dwell) and the dip.
"""

from __future__ import annotations

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from _common import write_json  # noqa: E402

from orv_gym.metrics import recruitment_events  # noqa: E402
from orv_gym.model import layout as L  # noqa: E402
from orv_gym.model.muscle import volume  # noqa: E402
from orv_gym.params import LPM, ControllerParams, preset  # noqa: E402
from orv_gym.simulation import simulate_arm  # noqa: E402
from orv_gym.tasks import QN_SWEEP_LPM, ArmTask  # noqa: E402

RESULTS = REPO / "benchmarks" / "results"


def run(valve: str, law: str, qn_lpm: float) -> dict:
    params = preset("default", valve_type=valve, **{"valve.nominal_flow_m3_s": qn_lpm * LPM})
    result = simulate_arm(params, ArmTask(), ControllerParams(law=law))
    traj, m = result.trajectory, result.metrics
    result_plant = ArmTask().apply(params)
    p = L.pack_params(result_plant)
    events = recruitment_events(traj.time, traj.recruitment)
    row = {"valve": valve, "law": law, "qn_lpm": qn_lpm, "status": result.status,
           "recruit_deg": m["recruit_angles_deg"][0] if m["recruit_angles_deg"] else None,
           "dwell_s": m["dwell_s"], "dip_deg": m["dip_deg"], "iae": m["iae"]}
    if events:
        i = events[0]
        x_b = p[L.P_XB0] + p[L.P_LEVER] * traj.angle[i]
        geometric = volume(x_b, p[L.P_L0], p[L.P_R0], p[L.P_A], p[L.P_B])
        unit = int(traj.recruitment[i]) - 1
        fluid = traj.states[i, L.state_slices(result_plant.n_units, result_plant.n_spools)["fluid_volume"]][unit]
        slack = max(geometric - fluid, 0.0)
        row["slack_volume_m3"] = slack
        row["fill_rate_m3_s"] = slack / m["dwell_s"] if m["dwell_s"] else None
    return row


def main() -> int:
    rows = [run(v, law, q) for v in ("orv", "mvs") for law in ("study", "corrected") for q in QN_SWEEP_LPM]
    for r in rows:
        print(r)
    out = RESULTS / "qn_dwell.json"
    write_json(out, {"rows": rows})
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

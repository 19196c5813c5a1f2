"""The command line ``orv-simulate`` (``python -m orv_gym.cli.simulate``): options, outputs and errors.

Runs :func:`orv_gym.cli.simulate.main` in-process (fast: the compiled model is
loaded once) except one subprocess test that proves the module entry point.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from orv_gym.cli import simulate as cli

REPO = Path(__file__).resolve().parents[1]

ARM_KEYS = {
    "iae": float,
    "efficiency": float,
    "recruit_angles_deg": list,
    "max_abs_error_deg": float,
    "final_error_deg": float,
    "valve": str,
    "preset": str,
    "solver": str,
    "sim_time_s": float,
    "wall_time_s": float,
    "scenario": str,
    "status": str,
    "units": int,
    "dtheta_deg": float,
    "mass_kg": float,
    "period_s": float,
    "kth": float,
    "qn_lpm": float,
}


def _strict_loads(text: str):
    """json.loads that refuses NaN / Infinity (not valid JSON)."""

    def refuse(name):
        raise ValueError(f"non-JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def run_json(capsys, *argv: str) -> dict:
    code, out, err = run(capsys, "--json", *argv)
    assert code == 0, err
    return _strict_loads(out)  # the whole of stdout is the one object


def run_error(capsys, *argv: str) -> str:
    with pytest.raises(SystemExit) as excinfo:
        cli.main(list(argv))
    captured = capsys.readouterr()
    assert excinfo.value.code == 2
    assert captured.out == ""
    assert "Traceback" not in captured.err
    last = captured.err.strip().splitlines()[-1]
    assert "error:" in last
    return last


# ---------------------------------------------------------------------------
# arm scenario


def test_default_json_has_the_contract_keys_and_sane_values(capsys):
    data = run_json(capsys)
    for key, kind in ARM_KEYS.items():
        assert key in data, key
        assert isinstance(data[key], kind), (key, data[key])
    assert "dip_deg" in data
    assert data["scenario"] == "arm"
    assert data["status"] == "ok"
    assert (data["valve"], data["solver"], data["preset"]) == ("orv", "fast", "default")
    assert (data["dtheta_deg"], data["mass_kg"], data["period_s"], data["kth"]) == (20.0, 2.2, 0.5, 1.0)
    assert data["units"] == 2
    assert data["qn_lpm"] == pytest.approx(63.0)
    assert data["iae"] > 0
    assert 0 < data["efficiency"] < 1
    assert len(data["recruit_angles_deg"]) == 1
    assert -20.0 < data["recruit_angles_deg"][0] < 0.0
    assert isinstance(data["dip_deg"], float)
    assert data["max_abs_error_deg"] >= abs(data["final_error_deg"])
    assert data["sim_time_s"] == pytest.approx(0.5)
    assert data["wall_time_s"] > 0


def test_mvs_valve(capsys):
    data = run_json(capsys, "--valve", "mvs")
    assert data["valve"] == "mvs"
    assert data["status"] == "ok"
    assert data["iae"] > 0
    assert 0 < data["efficiency"] < 1


def test_json_is_the_only_stdout(capsys):
    code, out, _ = run(capsys, "--json", "--valve", "mvs")
    assert code == 0
    assert out.endswith("\n") and out.count("\n") == 1
    assert isinstance(_strict_loads(out), dict)


def test_options_reach_the_model(capsys):
    data = run_json(capsys, "--qn", "4", "--units", "3", "--kth", "0.8", "--mass", "1.4", "--dtheta", "25")
    assert data["qn_lpm"] == 4.0
    assert data["units"] == 3
    assert (data["kth"], data["mass_kg"], data["dtheta_deg"]) == (0.8, 1.4, 25.0)
    base = run_json(capsys, "--units", "3", "--kth", "0.8", "--mass", "1.4", "--dtheta", "25")
    assert data["iae"] != base["iae"]  # the valve flow was applied


def test_human_summary(capsys):
    code, out, _ = run(capsys)
    assert code == 0
    assert "IAE" in out
    for word in ("efficiency", "recruitment", "dip", "status", "orv", "default", "fast", "deg"):
        assert word in out
    with pytest.raises(json.JSONDecodeError):
        json.loads(out)


def test_plot_writes_a_png(capsys, tmp_path):
    path = tmp_path / "run.png"
    data = run_json(capsys, "--plot", str(path))
    assert path.stat().st_size > 0
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert data["plot"] == str(path)
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind


def test_nan_becomes_null():
    data = cli.plain({"a": np.float64("nan"), "b": [np.int64(3), np.inf], "c": np.array([1.5, np.nan])})
    assert data == {"a": None, "b": [3, None], "c": [1.5, None]}
    assert type(data["b"][0]) is int
    json.dumps(data, allow_nan=False)


def test_sample_indices_keep_the_last():
    for count in (1, 7, 1000, 1001, 10731):
        idx = cli.sample_indices(count)
        assert idx[0] == 0 and idx[-1] == count - 1
        assert len(idx) <= cli.MAX_SERIES_POINTS + 1
        assert np.all(np.diff(idx) > 0)


# ---------------------------------------------------------------------------
# bench scenario


def _first_above_half_final(time, pressure) -> float:
    pressure = np.asarray(pressure)
    assert pressure[-1] > 0
    return float(np.asarray(time)[np.argmax(pressure > 0.5 * pressure[-1])])


def test_bench_json_time_series(capsys):
    data = run_json(capsys, "--scenario", "bench")
    assert data["scenario"] == "bench"
    assert (data["valve"], data["preset"], data["solver"]) == ("orv", "bench", "fast")
    assert data["status"] == "ok"
    for key in ("sim_time_s", "wall_time_s", "supply_min_kpa", "final_pressures_kpa", "first_pressurized_s"):
        assert key in data
    t = data["time_s"]
    assert 10 < len(t) <= cli.MAX_SERIES_POINTS + 1
    assert len(data["supply_pressure_pa"]) == len(t)
    assert len(data["spool_m"]) == len(t)
    assert len(data["muscle_pressures_pa"]) == 2
    assert all(len(p) == len(t) for p in data["muscle_pressures_pa"])
    assert t[0] == 0.0 and t[-1] == pytest.approx(data["sim_time_s"])
    assert np.all(np.diff(t) > 0)
    p1, p2 = data["muscle_pressures_pa"]
    assert _first_above_half_final(t, p1) < _first_above_half_final(t, p2)
    assert data["first_pressurized_s"][0] < data["first_pressurized_s"][1]


def test_bench_human_summary(capsys):
    code, out, _ = run(capsys, "--scenario", "bench")
    assert code == 0
    assert "bench" in out and "muscle 1" in out and "muscle 2" in out and "kPa" in out


def test_bench_plot(capsys, tmp_path):
    path = tmp_path / "bench.png"
    code, _, _ = run(capsys, "--scenario", "bench", "--plot", str(path))
    assert code == 0
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# ---------------------------------------------------------------------------
# bad input: exit 2, a one-line message naming the value, never a traceback

BAD_INPUTS = [
    (["--dtheta", "nan"], "nan"),
    (["--dtheta", "-5"], "-5"),
    (["--dtheta", "0"], "0"),
    (["--mass", "0"], "0"),
    (["--mass", "inf"], "inf"),
    (["--mass", "abc"], "abc"),
    (["--period", "-0.5"], "-0.5"),
    (["--period", "nan"], "nan"),
    (["--qn", "0"], "0"),
    (["--qn", "-63"], "-63"),
    (["--qn", "inf"], "inf"),
    (["--kth", "0"], "0"),
    (["--kth", "1.5"], "1.5"),
    (["--kth", "-0.2"], "-0.2"),
    (["--kth", "nan"], "nan"),
    (["--units", "1"], "1"),
    (["--units", "17"], "17"),
    (["--units", "2.5"], "2.5"),
    (["--preset", "nope"], "nope"),
    (["--valve", "xyz"], "xyz"),
    (["--solver", "euler"], "euler"),
    (["--dtheta", "80"], "80"),  # leaves the muscle window (ParameterError from the model)
    (["--mass", "10"], "10"),  # more than the muscles can hold (ParameterError from the model)
    (["--preset", "bench"], "bench"),  # bench preset with the arm scenario
    (["--scenario", "bench", "--dtheta", "20"], "--dtheta"),
    (["--scenario", "bench", "--valve", "mvs"], "--valve"),
    (["--scenario", "bench", "--qn", "10"], "--qn"),
    (["--scenario", "bench", "--preset", "default"], "default"),
    (["--plot", "figure.jpg"], "figure.jpg"),
]


@pytest.mark.parametrize("argv,needle", BAD_INPUTS, ids=[" ".join(a) for a, _ in BAD_INPUTS])
def test_bad_input_exits_2_naming_the_value(capsys, argv, needle):
    message = run_error(capsys, *argv)
    assert needle in message


def test_model_refusals_are_reported_as_such(capsys):
    assert "refused" in run_error(capsys, "--dtheta", "80")
    assert "refused" in run_error(capsys, "--mass", "10")


def test_plot_errors_come_before_simulating(capsys, tmp_path, monkeypatch):
    def boom(*args, **kwargs):
        raise AssertionError("simulated despite a bad --plot")

    monkeypatch.setattr(cli, "simulate_arm", boom)
    monkeypatch.setattr(cli, "simulate_bench", boom)
    missing = tmp_path / "missing" / "run.png"
    assert "missing" in run_error(capsys, "--plot", str(missing))
    assert "run.txt" in run_error(capsys, "--plot", str(tmp_path / "run.txt"))
    assert "bench.pdf" in run_error(capsys, "--scenario", "bench", "--plot", str(tmp_path / "bench.pdf"))
    assert not (tmp_path / "missing").exists()


# ---------------------------------------------------------------------------
# the module entry point, and the reference solver


def test_module_entry_point_subprocess():
    proc = subprocess.run(
        [sys.executable, "-m", "orv_gym.cli.simulate", "--json"],
        cwd=REPO, capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    data = _strict_loads(proc.stdout)
    assert data["status"] == "ok" and data["valve"] == "orv"
    assert data["iae"] > 0


def test_reference_solver_agrees_with_fast(capsys):
    """One reference-solver run of the reference case (~8 s here)."""
    ref = run_json(capsys, "--solver", "reference")
    fast = run_json(capsys)
    assert ref["solver"] == "reference" and ref["status"] == "ok"
    assert ref["iae"] == pytest.approx(fast["iae"], rel=0.05)
    assert ref["efficiency"] == pytest.approx(fast["efficiency"], rel=0.05)
    assert ref["recruit_angles_deg"][0] == pytest.approx(fast["recruit_angles_deg"][0], abs=0.5)
    assert math.isfinite(ref["max_abs_error_deg"])

"""agents/train_learned.sh and agents/evaluate_learned.sh read the best fixed k_th from the search's result files."""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import pytest

from orv_gym.evaluation import parse_policy

REPO = Path(__file__).resolve().parents[1]
SCRIPTS = [REPO / "agents" / "train_learned.sh", REPO / "agents" / "evaluate_learned.sh"]
SEARCH = REPO / "docs" / "results" / "learned" / "search"
VALVES = ("orv", "mvs")


def _best_kth_function(script: Path) -> str:
    match = re.search(r"^best_kth\(\) \{\n.*?^\}\n", script.read_text(), flags=re.M | re.S)
    assert match, f"{script.name} defines no best_kth function"
    return match.group(0)


def _script_kth(valve: str) -> str:
    """What the scripts' ``best_kth <valve>`` prints, run from the checkout as the scripts are."""
    function = _best_kth_function(SCRIPTS[0])
    run = subprocess.run(["bash", "-c", f"set -euo pipefail\n{function}best_kth {valve}"], cwd=REPO,
                         capture_output=True, text=True, check=True)
    return run.stdout.strip()


def _searched(valve: str) -> float:
    return json.loads((SEARCH / f"kth_{valve}_best.json").read_text())["best"]["params"]["kth"]


def test_both_scripts_read_k_th_the_same_way_and_type_none():
    assert _best_kth_function(SCRIPTS[0]) == _best_kth_function(SCRIPTS[1])
    for script in SCRIPTS:
        code = "\n".join(line for line in script.read_text().splitlines() if not line.lstrip().startswith("#"))
        assert not re.search(r"\bk(th|o|m)=[0-9]", code, flags=re.I), f"{script.name} hard-codes a k_th"


@pytest.mark.parametrize("valve", VALVES)
def test_the_scripts_k_th_is_the_searchs_best(valve):
    assert _script_kth(valve) == f"{_searched(valve):.3f}"


@pytest.mark.parametrize("folder", ["", "units3", "robustness"])
def test_the_committed_evaluations_were_run_against_the_scripts_k_th(folder):
    data = json.loads((REPO / "docs" / "results" / "learned" / folder / "over_seeds.json").read_text())
    kth = {valve: _script_kth(valve) for valve in VALVES}
    assert f"--reference-kth orv={kth['orv']} mvs={kth['mvs']}" in data["command"]
    for group in data["groups"]:
        assert group["reference"] == parse_policy(f"baseline:kth={kth[group['valve']]}").label, group["group"]


@pytest.mark.parametrize("valve", VALVES)
def test_the_shipped_residual_policies_were_trained_on_the_scripts_k_th(valve):
    for config in sorted((REPO / "agents" / "models" / f"{valve}_residual").glob("seed_*/config.json")):
        assert json.loads(config.read_text())["env_kwargs"]["kth"] == float(_script_kth(valve)), config


def test_a_missing_search_result_stops_the_script(tmp_path):
    function = _best_kth_function(SCRIPTS[1])
    run = subprocess.run(["bash", "-c", f"set -euo pipefail\n{function}k=$(best_kth orv)\necho reached"],
                         cwd=tmp_path, capture_output=True, text=True)
    assert run.returncode != 0 and "reached" not in run.stdout and "kth_orv_best.json" in run.stderr

"""The documentation: the site builds with every warning an error, the README is the front door it promises,
the numbers it shows come from the result files, and the conventions researchers expect hold (a version in
pyproject.toml that orv_gym reports, a changelog entry for every env version, a citation file).

The site build is a test rather than a separate CI step so that ``python -m pytest`` catches a broken page or
cross-reference locally, as CI does (CI runs the same command on a fresh clone).
"""

from __future__ import annotations

import importlib
import inspect
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import gymnasium as gym
import pytest
import yaml

import orv_gym
from orv_gym.evaluation import headline
from orv_gym.versions import VERSIONS, env_id

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())
# a tracker number: "issue 13", "issues 5 and 12", "Issue 12's", "issue #4"
TRACKER = re.compile(r"\bissues?\s*#?\s*\d+", re.IGNORECASE)


def test_the_site_builds_with_warnings_as_errors_and_every_reference_checked(tmp_path):
    cmd = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-n", "-q", "-b", "html", str(REPO / "docs"),
           str(tmp_path / "html")]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-6000:]
    html = tmp_path / "html"
    for page in ("index", "getting-started", "environments", "environments/orv-arm", "environments/mvs-arm",
                 "model", "baselines", "training", "learned-control", "yardsticks", "reproduction", "performance",
                 "sweeps", "robustness", "api", "development", "changelog"):
        assert (html / f"{page}.html").is_file(), page
    # the generated parts are there: the env reference from the docstring, a results table from over_seeds.json
    orv_page = (html / "environments" / "orv-arm.html").read_text()
    assert "Observation Space" in orv_page and "fault_payload_time_s" in orv_page and env_id("orv") in orv_page
    learned = (html / "learned-control.html").read_text()
    group = headline.read_over_seeds(REPO / "docs/results/learned/over_seeds.json")["groups"][0]
    assert f"{group['iae_ratio_iqm']:.3f}" in learned


def test_the_directives_fail_the_build_on_a_missing_key_file_or_heading():
    sys.path.insert(0, str(REPO / "docs" / "_ext"))
    try:
        orv_docs = importlib.import_module("orv_docs")
    finally:
        sys.path.remove(str(REPO / "docs" / "_ext"))
    text = "# Title\n\n## A\n\none\n\n### A.1\n\ntwo\n\n## B\n\nthree\n"
    assert orv_docs.markdown_section(text, "A").split() == ["one", "###", "A.1", "two"]
    assert orv_docs.markdown_section(text, None).lstrip().startswith("## A")
    with pytest.raises(ValueError, match="no heading 'C'.*'A', 'A.1', 'B'"):
        orv_docs.markdown_section(text, "C")
    data = {"groups": [{"group": "orv_threshold", "x": [1.5, 2.5]}, {"group": "mvs_threshold", "x": [3.0]}]}
    assert orv_docs.lookup(data, "groups.group=mvs_threshold.x.0") == 3.0
    assert orv_docs.lookup(data, "groups.1.group") == "mvs_threshold"
    with pytest.raises(KeyError, match="0 elements with group = 'nope'"):
        orv_docs.lookup(data, "groups.group=nope.x")
    with pytest.raises(KeyError, match="no key 'y'"):
        orv_docs.lookup(data["groups"][0], "y")


# ---------------------------------------------------------------------------- the README: the front door


def test_readme_is_short_and_in_the_promised_order():
    text = README.read_text()
    assert len(text.splitlines()) <= 250
    headings = [line[3:].strip() for line in text.splitlines() if line.startswith("## ")]
    assert headings == ["Set-up (Python >= 3.11)", "Quickstart", "Environments", "Train and evaluate", "Results",
                        "Documentation", "Citing"]
    before_setup = text.split("## Set-up")[0]
    assert before_setup.count("![") == 1  # one figure with the three sentences
    blocks = re.findall(r"```bash\n(.*?)```", text.split("## Quickstart")[0], flags=re.S)
    assert blocks == ["pip install -e . && python -m orv_gym.precompile && python evaluate.py\n"
                      'pip install -e ".[test]" && python -m pytest\n']
    quickstart = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(quickstart) == 1 and len(quickstart[0].splitlines()) <= 14
    assert all(s in quickstart[0] for s in ("gym.make", ".reset(", ".step(", "BaselinePolicy"))


def test_readme_environment_table_is_what_the_envs_are():
    """Ids, action sizes per mode and observation sizes in the README's table against gym.make; the task ranges."""
    from orv_gym.versions import LATEST_VERSION

    lo, hi = VERSIONS[LATEST_VERSION].mass_range_kg
    assert f"{lo:.1f}-{hi:.1f} kg" in README.read_text()
    rows = [line for line in README.read_text().splitlines() if line.startswith("| `orv_gym/")]
    assert [re.match(r"\| `([^`]+)`", r).group(1) for r in rows] == [env_id("orv"), env_id("mvs")]
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        modes = dict(re.findall(r"`(\w+)` \((\d+)\)", cells[2]))
        assert set(modes) == {"direct", "residual", "threshold"}
        for mode, size in modes.items():
            env = gym.make(cells[0].strip("`"), action_mode=mode)
            assert env.action_space.shape == (int(size),), (cells[0], mode)
            assert env.observation_space.shape == (int(cells[3]),), cells[0]
            env.close()


def test_readme_results_table_is_the_one_the_result_files_give():
    block = headline.readme_block(headline.read_over_seeds(REPO / "docs/results/learned/over_seeds.json"),
                                  REPO / "agents" / "models")
    assert block in README.read_text(), "rerun: python -m orv_gym.evaluation.headline --table-only"
    assert headline.main(["--check", "--results", str(REPO / "docs/results/learned"), "--readme", str(README),
                          "--models", str(REPO / "agents/models")]) == 0


def test_readme_figures_and_links_exist():
    text = README.read_text()
    targets = re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text)
    local = [t for t in targets if not t.startswith("http")]
    assert local and all((REPO / t).exists() for t in local), [t for t in local if not (REPO / t).exists()]


def test_headline_results_table_and_readme_block(tmp_path):
    data = {"groups": [{
        "group": "orv_threshold_robust", "valve": "orv", "reference": "baseline:kth=0.9", "seeds": [0, 1],
        "iae_ratio_iqm": 0.5, "iae_ratio_ci95": [0.4, 0.61], "efficiency_diff_iqm": -0.01,
        "efficiency_diff_ci95": [-0.02, 0.0], "worst_condition_ratio": 1.5, "worst_seed_condition_ratio": 2.25,
        "failures": 0,
    }]}
    table = headline.results_table(data)
    assert ("| learned `k_th` schedule (threshold mode), trained on randomized plants | ORV | 2 | baseline, "
            "`k_th` = 0.9 | 0.500 [0.400, 0.610] | -0.0100 [-0.0200, +0.0000] | 1.50 x / 2.25 x | 0 |") in table
    assert "randomized" not in headline.results_table(data, exclude=("_robust",))
    assert "randomized" not in headline.results_table(data, include=headline.README_GROUPS)
    assert "randomized" in headline.results_table(data, include=("orv_threshold_robust",))
    # with the baseline's frontier measured, the table leads with that yardstick
    data["groups"][0]["frontier"] = {
        "iae_ratio_matched_efficiency_iqm": 0.3, "iae_ratio_matched_efficiency_ci95": [0.25, 0.35],
        "efficiency_gain_matched_iae_iqm": 0.05, "efficiency_gain_matched_iae_ci95": [0.04, 0.06],
        "dominated_seeds": [1], "worst_matched_condition_ratio": 1.25, "worst_seed_matched_condition_ratio": 1.75,
        "worst_matched_condition_ratio_per_seed": {"10": 1.75, "2": 1.25},
    }
    assert ("| 2 | 0.300 [0.250, 0.350] | +0.0500 [+0.0400, +0.0600] | 1 / 2 | baseline, `k_th` = 0.9 | 0.500 "
            "[0.400, 0.610] | -0.0100 [-0.0200, +0.0000] | 1.25 x / 1.75 x | 0 | 2: 1.25, 10: 1.75 |"
            ) in headline.results_table(data)  # every seed's worst condition, by seed
    del data["groups"][0]["frontier"]
    readme = tmp_path / "README.md"
    readme.write_text(f"before\n{headline.README_START}\nstale\n{headline.README_END}\nafter\n")
    common = ["--results", str(tmp_path), "--readme", str(readme), "--models", str(tmp_path)]
    assert headline.main(["--check", *common]) == 2  # no results yet
    (tmp_path / "over_seeds.json").write_text(__import__("json").dumps(data))
    assert headline.main(["--check", *common]) == 1
    assert headline.main(["--table-only", *common]) == 0
    assert headline.main(["--check", *common]) == 0
    assert readme.read_text().startswith("before\n") and readme.read_text().endswith("after\n")
    with pytest.raises(headline.EvaluationError, match="no results block"):
        headline.replace_readme_block("no markers", "x")


# ---------------------------------------------------------------------------- version, changelog, citation


def test_version_is_pyproject_s_and_everything_agrees():
    version = PYPROJECT["project"]["version"]
    assert orv_gym.__version__ == version, (
        f"orv_gym.__version__ {orv_gym.__version__} != pyproject.toml {version}: the installed metadata is stale, "
        "reinstall with pip install -e .")
    changelog = (REPO / "CHANGELOG.md").read_text()
    releases = re.findall(r"^## \[([^\]]+)\]", changelog, flags=re.M)
    assert releases and releases[0] == version  # the newest entry is this version
    citation = yaml.safe_load((REPO / "CITATION.cff").read_text())
    assert str(citation["version"]) == version


def test_changelog_records_every_env_version():
    changelog = (REPO / "CHANGELOG.md").read_text()
    entries = re.findall(r"^### Environments: (.*)$", changelog, flags=re.M)
    for name in VERSIONS:
        assert any(f"`{env_id('orv', name)}`" in e and f"`{env_id('mvs', name)}`" in e for e in entries), name


def test_citation_file_cites_the_package_and_the_study():
    citation = yaml.safe_load((REPO / "CITATION.cff").read_text())
    assert citation["cff-version"] == "1.2.0" and citation["type"] == "software"
    assert citation["title"].startswith("orv_gym") and citation["authors"] and citation["message"]
    study = next(r for r in citation["references"] if r["type"] == "article")
    assert study["journal"] == "Bioinspiration & Biomimetics" and study["volume"] == 17 and study["year"] == 2022
    assert study["start"] == "026001" and study["authors"][0]["family-names"] == "Vemula"
    assert "orderly recruitment valve" in study["title"]


# ---------------------------------------------------------------------------- no tracker numbers


def _api_modules() -> list[str]:
    return re.findall(r"^\.\. automodule:: (\S+)", (REPO / "docs" / "api.md").read_text(), flags=re.M)


def _docstrings(module_name: str):
    module = importlib.import_module(module_name)
    yield module_name, module.__doc__ or ""
    for name, obj in vars(module).items():
        if name.startswith("_") or getattr(obj, "__module__", None) != module_name:
            continue
        yield f"{module_name}.{name}", getattr(obj, "__doc__", "") or ""
        if inspect.isclass(obj):
            for attr, member in vars(obj).items():
                if not attr.startswith("_") and callable(member):
                    yield f"{module_name}.{name}.{attr}", member.__doc__ or ""


# modules the API reference leaves out, and why; every other module of orv_gym is on docs/api.md
NOT_IN_API = {
    "orv_gym.model": "numba-compiled physics (docs/model.md says what it computes)",
    "orv_gym.integrate": "numba-compiled integrators (orv_gym.integrate.reference, scipy's, is documented)",
    "orv_gym.envs.kernel": "the numba-compiled env step",
    "orv_gym.envs.buffers": "the envs' run-time buffers (internal)",
    "orv_gym.envs.rendering": "the frames of render_mode (the env pages document rendering)",
    "orv_gym.envs.ranges": "an argument check of the envs (internal)",
    "orv_gym.envs._docs": "the env docstrings' text (rendered as the env pages)",
    "orv_gym.cli": "the command lines' package (its modules are documented)",
    "orv_gym.cli.arguments": "argument types shared by the command lines (internal)",
    "orv_gym._compile_note": "the one-line note on stderr while numba compiles (internal)",
}


def test_the_api_reference_documents_every_public_module():
    import pkgutil

    modules = ["orv_gym", *(m.name for m in pkgutil.walk_packages(orv_gym.__path__, "orv_gym."))]
    documented = set(_api_modules())

    def left_out(name: str) -> bool:
        return any(name == k or (name.startswith(k + ".") and name != "orv_gym.integrate.reference")
                   for k in NOT_IN_API)

    missing = [m for m in modules if m not in documented and not left_out(m)]
    assert not missing, f"add these modules to docs/api.md (or to NOT_IN_API with the reason): {missing}"
    assert not [m for m in documented if m not in modules], "docs/api.md names a module that does not exist"


def test_no_tracker_numbers_in_user_facing_text():
    texts = {str(p.relative_to(REPO)): p.read_text() for p in
             [README, REPO / "CHANGELOG.md", REPO / "CITATION.cff", *sorted((REPO / "docs").rglob("*.md"))]}
    from orv_gym.cli import evaluate, simulate, train
    from orv_gym.sweeps import search

    for parser_module in (evaluate, simulate, train, search, headline):
        texts[f"{parser_module.__name__} --help"] = parser_module.build_parser().format_help()
    modules = _api_modules()
    assert "orv_gym.envs.orv_arm" in modules and len(modules) > 30
    for module_name in modules:
        texts.update(dict(_docstrings(module_name)))
    found = {where: TRACKER.findall(text) for where, text in texts.items() if TRACKER.search(text)}
    assert not found, found


def test_the_tracker_pattern_catches_what_it_must():
    for text in ("(issue 14)", "issues 5 and 12", "Issue 12's targets", "see issue #3"):
        assert TRACKER.search(text), text
    for text in ("an issue with the valve", "the issue's lead", "issued 3 commands"):
        assert not TRACKER.search(text), text

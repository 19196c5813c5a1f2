"""docs/performance.md's measured figures are generated from benchmarks/results/ (benchmarks/performance_doc.py)."""

from __future__ import annotations

import importlib.util
import json
import re
import shutil
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PAGE = REPO / "docs" / "performance.md"
RESULTS = REPO / "benchmarks" / "results"


@pytest.fixture(scope="module")
def generator():
    spec = importlib.util.spec_from_file_location("performance_doc", REPO / "benchmarks" / "performance_doc.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def _outside_blocks(text: str) -> str:
    return re.sub(r"<!-- generated:([\w-]+) .*?-->.*?<!-- generated:\1:end -->", "", text, flags=re.S)


def test_the_page_is_what_the_result_files_say(generator):
    assert generator.main(["--check"]) == 0, "docs/performance.md is stale: run python benchmarks/performance_doc.py"


def test_the_page_names_its_generator_at_the_top(generator):
    opening = PAGE.read_text().split("\n## ", 1)[0]
    assert generator.COMMAND in opening and "--check" in opening


def test_no_measured_number_is_typed_outside_the_generated_blocks():
    # a decimal with a unit is a measurement; whole configuration values (6 substeps, seeds 0-7, N = 32) are not
    typed = re.findall(r"\b\d+\.\d+ ?(?:us|ms|s|min|deg|kPa|x|%)(?![\w-])", _outside_blocks(PAGE.read_text()))
    assert not typed, typed


def test_a_changed_result_file_makes_the_page_stale(generator, tmp_path, capsys):
    results = tmp_path / "results"
    results.mkdir()
    for _, file in generator.BLOCKS.values():
        shutil.copy(RESULTS / file, results / file)
    data = json.loads((results / "bench_env.json").read_text())
    data["env"]["orv/direct_random"]["us_per_step_median"] *= 1.5
    (results / "bench_env.json").write_text(json.dumps(data))
    page = tmp_path / "performance.md"
    shutil.copy(PAGE, page)
    assert generator.main(["--check", "--page", str(page), "--results", str(results)]) == 1
    assert "stale" in capsys.readouterr().err
    assert generator.main(["--page", str(page), "--results", str(results)]) == 0
    assert generator.main(["--check", "--page", str(page), "--results", str(results)]) == 0
    figure = f"{data['env']['orv/direct_random']['us_per_step_median']:.1f} us"
    assert figure in page.read_text() and figure not in PAGE.read_text()
    assert _outside_blocks(page.read_text()) == _outside_blocks(PAGE.read_text())  # the prose is left alone


def test_a_page_without_a_blocks_markers_is_refused(generator, tmp_path, capsys):
    page = tmp_path / "performance.md"
    page.write_text(PAGE.read_text().replace(generator.end_marker("cold-start"), ""))
    assert generator.main(["--page", str(page)]) == 2
    assert "generated:cold-start" in capsys.readouterr().err

"""Every test can fail: tests/tools/list_assertless.py finds no assert-less test without a reason."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import textwrap
from pathlib import Path

TESTS = Path(__file__).resolve().parent
SCRIPT = TESTS / "tools" / "list_assertless.py"


def _tool():
    spec = importlib.util.spec_from_file_location("list_assertless", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


def test_no_test_function_lacks_an_assert_or_a_reason():
    found = _tool().scan([TESTS])
    unexplained = [str(f) for f in found if f.reason is None]
    assert not unexplained, "assert-less tests without a '# can-fail: why' comment:\n" + "\n".join(unexplained)


def test_the_tool_tells_checking_tests_from_the_rest(tmp_path):
    source = textwrap.dedent('''
        import pytest
        from pytest import raises


        def helper():
            assert True


        def test_asserts():
            assert 1 + 1 == 2


        def test_raises_in_with():
            with pytest.raises(ValueError):
                int("x")


        def test_raises_bare():
            raises(ValueError, int, "x")


        def test_only_prints():
            print("nothing checked")


        def test_assert_only_in_a_nested_function():
            def check():
                assert False
            helper()


        @pytest.mark.parametrize("x", [1])
        # can-fail: helper() asserts
        def test_explained_above(x):
            helper()


        def test_explained_inside():
            helper()  # can-fail: helper() asserts


        def test_empty_reason_is_no_reason():
            helper()  # can-fail:


        class TestGroup:
            def test_method_without_assert(self):
                helper()

            def test_method_with_assert(self):
                assert helper() is None


        class Other:
            def test_not_collected(self):
                pass
        ''')
    path = tmp_path / "test_sample.py"
    path.write_text(source)
    (tmp_path / "sample_helpers.py").write_text("def test_not_a_test_file():\n    pass\n")
    tool = _tool()
    found = {f.name: f.reason for f in tool.scan([tmp_path])}
    assert found == {
        "test_only_prints": None,
        "test_assert_only_in_a_nested_function": None,
        "test_explained_above": "helper() asserts",
        "test_explained_inside": "helper() asserts",
        "test_empty_reason_is_no_reason": None,
        "test_method_without_assert": None,
    }
    run = subprocess.run([sys.executable, str(SCRIPT), str(tmp_path)], capture_output=True, text=True)
    assert run.returncode == 1
    assert "test_only_prints" in run.stdout and "test_explained_above" not in run.stdout
    run = subprocess.run([sys.executable, str(SCRIPT), "--all", str(path)], capture_output=True, text=True)
    assert "test_explained_above" in run.stdout and "(can-fail: helper() asserts)" in run.stdout
    path.write_text("def test_fine():\n    assert True\n")
    assert subprocess.run([sys.executable, str(SCRIPT), str(tmp_path)], capture_output=True).returncode == 0
    missing = subprocess.run([sys.executable, str(SCRIPT), str(tmp_path / "nope")], capture_output=True, text=True)
    assert missing.returncode == 2 and "nope" in missing.stderr

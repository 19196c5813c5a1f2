"""List the test functions that cannot fail on their own: no ``assert`` and no ``pytest.raises`` in their body.

    python tests/tools/list_assertless.py              # tests/: the unexplained ones; exit 1 if there are any
    python tests/tools/list_assertless.py --all        # also the explained ones, with their reasons
    python tests/tools/list_assertless.py tests/test_envs.py

A test function (``test*`` at module level, or a method of a ``Test*`` class) counts as checking something
when its own body holds an ``assert`` statement or a ``pytest.raises(...)`` (a ``with`` block or a call).
Nothing else counts: not a call of a helper that asserts, nor an assert inside a function defined in the
test (it may never be called). Such a test is listed unless it explains, in a comment between its first
decorator and its last line, why it can still fail::

    # can-fail: np.testing.assert_array_equal raises on a difference

(the reason after ``can-fail:`` must not be empty). ``tests/test_assertless.py`` runs this over ``tests/``
and fails on any unexplained one, so the review stays repeatable.
"""

from __future__ import annotations

import argparse
import ast
import io
import re
import sys
import tokenize
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1]
MARKER = re.compile(r"#\s*can-fail:\s*(\S.*)$")


@dataclass(frozen=True)
class Finding:
    """A test function without an assert of its own; ``reason`` is its ``# can-fail:`` comment (None: none)."""

    path: Path
    line: int
    name: str
    reason: str | None

    def __str__(self) -> str:
        try:
            path = self.path.resolve().relative_to(Path.cwd())
        except ValueError:
            path = self.path
        where = f"{path}:{self.line}: {self.name}"
        return where if self.reason is None else f"{where}  (can-fail: {self.reason})"


def _is_pytest_raises(node: ast.AST) -> bool:
    """``pytest.raises(...)`` or a bare ``raises(...)`` (``from pytest import raises``)."""
    if not isinstance(node, ast.Call):
        return False
    func = node.func
    if isinstance(func, ast.Attribute):
        return func.attr == "raises" and isinstance(func.value, ast.Name) and func.value.id == "pytest"
    return isinstance(func, ast.Name) and func.id == "raises"


def _own_nodes(function: ast.FunctionDef | ast.AsyncFunctionDef) -> Iterator[ast.AST]:
    """Every node of ``function``'s body, not descending into functions, lambdas or classes defined there."""
    nested = (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)
    stack: list[ast.AST] = [node for node in function.body if not isinstance(node, nested)]
    while stack:
        node = stack.pop()
        yield node
        stack.extend(child for child in ast.iter_child_nodes(node) if not isinstance(child, nested))


def checks_something(function: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    """Whether ``function``'s own body has an ``assert`` statement or a ``pytest.raises(...)``."""
    return any(isinstance(node, ast.Assert) or _is_pytest_raises(node) for node in _own_nodes(function))


def test_functions(tree: ast.Module) -> Iterator[ast.FunctionDef | ast.AsyncFunctionDef]:
    """The functions pytest collects by name: module-level ``test*`` and ``test*`` methods of ``Test*`` classes."""
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name.startswith("test"):
            yield node
        elif isinstance(node, ast.ClassDef) and node.name.startswith("Test"):
            for item in node.body:
                if isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef)) and item.name.startswith("test"):
                    yield item


def _comments(source: str) -> dict[int, str]:
    """Line number -> the text of the comment on that line."""
    out = {}
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            out[tok.start[0]] = tok.string
    return out


def findings(path: Path) -> list[Finding]:
    """The test functions of one file that check nothing of their own, with their ``# can-fail:`` reasons."""
    source = path.read_text()
    tree = ast.parse(source, filename=str(path))
    comments = _comments(source)
    out = []
    for function in test_functions(tree):
        if checks_something(function):
            continue
        first = min([function.lineno] + [d.lineno for d in function.decorator_list])
        last = function.end_lineno or function.lineno
        reasons = [m.group(1).strip() for line in range(first, last + 1)
                   if (m := MARKER.search(comments.get(line, "")))]
        out.append(Finding(path, function.lineno, function.name, "; ".join(reasons) if reasons else None))
    return out


def test_files(paths: Sequence[Path]) -> list[Path]:
    """The ``test_*.py`` files of ``paths`` (files as given, folders searched recursively), sorted."""
    files: set[Path] = set()
    for path in paths:
        if path.is_dir():
            files.update(path.rglob("test_*.py"))
        elif path.is_file():
            files.add(path)
        else:
            raise FileNotFoundError(f"no such file or folder: {path}")
    return sorted(files)


def scan(paths: Sequence[Path]) -> list[Finding]:
    """Every assert-less test function under ``paths``, explained or not."""
    return [f for file in test_files(paths) for f in findings(file)]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("paths", nargs="*", type=Path, default=[TESTS], help="test files or folders (default: tests/)")
    parser.add_argument("--all", action="store_true", help="also list the tests that explain why they can fail")
    args = parser.parse_args(argv)
    try:
        found = scan(args.paths)
    except (FileNotFoundError, SyntaxError) as exc:
        print(f"list_assertless: error: {exc}", file=sys.stderr)
        return 2
    unexplained = [f for f in found if f.reason is None]
    for f in found if args.all else unexplained:
        print(f)
    sys.stdout.flush()
    print(f"{len(found)} assert-less test function(s), {len(unexplained)} without a '# can-fail:' reason",
          file=sys.stderr)
    return 1 if unexplained else 0


if __name__ == "__main__":
    raise SystemExit(main())

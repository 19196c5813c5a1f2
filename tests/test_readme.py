"""Every shell and Python block of the README and of the docs pages a new user follows runs as written, in order,
on a fresh clone (training budgets made tiny).

The documents: README.md, docs/getting-started.md, and the pages whose commands a new user copies next
(docs/training.md, docs/sweeps.md). Each runs in a clone of its own, as a reader who starts there would, so one
document's run folders do not collide with another's. Slow (a cold numba compile in each clone, then every
command): ``python -m pytest -m slow tests/test_readme.py``.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOCUMENTS = ("README.md", "docs/getting-started.md", "docs/training.md", "docs/sweeps.md")
SHELL = ("bash", "sh", "shell", "console")
# training budgets: as written -> tiny (the only edits made to the documents' commands)
TINY = [
    ("--timesteps 500000", "--timesteps 300"),
    ("--timesteps 150000", "--timesteps 300"),
    ("--timesteps 160000", "--timesteps 400"),
    (" -n 2000 --eval-freq 1000 --eval-episodes 2", " -n 300 --eval-freq 150 --eval-episodes 1"),
    ("--timesteps 20000 --trials 16", "--timesteps 200 --trials 2"),
]


def blocks(text: str, languages: tuple[str, ...]) -> list[str]:
    """The bodies of the fenced code blocks in ``languages``, in order."""
    return [body for lang, body in re.findall(r"^```(\w+)\n(.*?)^```", text, flags=re.S | re.M) if lang in languages]


def shell_commands(text: str) -> list[str]:
    out = []
    for block in blocks(text, SHELL):
        for line in block.splitlines():
            command = line.split("  #", 1)[0].strip()  # the documents' trailing comments
            if command:
                out.append(command)
    return out


def adapt(command: str) -> str | None:
    """The command as the test runs it: None for pip installs (the test runs in the installed environment)."""
    if command.startswith("pip install"):
        return None
    for old, new in TINY:
        command = command.replace(old, new)
    # the installed orv-simulate belongs to whichever checkout was installed; run the clone's
    if command.startswith("orv-simulate"):
        command = "python -m orv_gym.cli.simulate" + command[len("orv-simulate"):]
    return command


def test_the_parser_finds_every_document_s_commands():
    texts = {doc: (REPO / doc).read_text() for doc in DOCUMENTS}
    readme = shell_commands(texts["README.md"])
    assert readme[0].startswith("pip install -e .") and readme[1].startswith('pip install -e ".[test]"')
    assert any(c.startswith("python train.py") for c in readme) and blocks(texts["README.md"], ("python",))
    for doc in DOCUMENTS[1:]:
        assert shell_commands(texts[doc]), doc
    guide = shell_commands(texts["docs/getting-started.md"])
    train = next(i for i, c in enumerate(guide) if c.startswith("python train.py --env"))
    uses = next(i for i, c in enumerate(guide) if "runs/orv_sac --grid" in c)
    assert train < uses  # a run is created before it is evaluated
    assert blocks(texts["docs/getting-started.md"], ("python",))
    assert not blocks(texts["docs/sweeps.md"], ("python",))  # the cluster commands are ```text, not run
    every = "\n".join(texts.values())
    for old, _ in TINY:
        assert old in every, old
    commands = [c for doc in DOCUMENTS for c in shell_commands(texts[doc])]
    # every training command states its budget, so that TINY can shrink it (the defaults train for minutes)
    for c in commands:
        if c.startswith("python train.py") and "--resume" not in c:
            assert "--timesteps" in c, c
        if c.startswith("python -m rl_zoo3.train"):
            assert " -n " in c, c


@pytest.mark.slow
@pytest.mark.parametrize("document", DOCUMENTS)
def test_every_command_of_the_document_runs_in_order_on_a_fresh_clone(tmp_path, document):
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "--quiet", str(REPO), str(clone)], check=True, timeout=300)
    text = (clone / document).read_text()
    env = {**os.environ, "PYTHONPATH": str(clone)}
    ran = []
    for command in shell_commands(text):
        adapted = adapt(command)
        if adapted is None:
            continue
        argv = shlex.split(adapted)
        if argv[0] == "python":
            argv[0] = sys.executable
        proc = subprocess.run(argv, cwd=clone, env=env, capture_output=True, text=True, timeout=1800)
        assert proc.returncode == 0, f"{command}\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
        ran.append(command)
    script = "\n".join(blocks(text, ("python",)))
    if script:
        proc = subprocess.run([sys.executable, "-c", script], cwd=clone, env=env, capture_output=True, text=True,
                              timeout=900)
        assert proc.returncode == 0, proc.stderr[-3000:]
    assert ran
    if document == "docs/getting-started.md":
        assert (clone / "results" / "reproduction.md").is_file()  # --study paper writes to --out ...
    if document == "docs/training.md":
        assert any("rl_zoo3.enjoy" in c for c in ran)
    # ... and no command touches the tracked files
    assert not subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=clone,
                              capture_output=True, text=True).stdout.strip()

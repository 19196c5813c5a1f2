"""Every command of the README runs as written, in order, on a fresh clone (training budgets made tiny).

Slow (a cold numba compile in the clone, then every command): ``python -m pytest -m slow tests/test_readme.py``.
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
# training budgets: as written -> tiny (the only edits made to the README's commands)
TINY = [
    ("--timesteps 150000", "--timesteps 300"),
    ("--timesteps 160000", "--timesteps 400"),
    (" -n 2000 --eval-freq 1000 --eval-episodes 2", " -n 300 --eval-freq 150 --eval-episodes 1"),
    ("--timesteps 20000 --trials 16", "--timesteps 200 --trials 2"),
]


def readme_blocks(text: str, language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", text, flags=re.S)


def bash_commands(text: str) -> list[str]:
    out = []
    for block in readme_blocks(text, "bash"):
        for line in block.splitlines():
            command = line.split("  #", 1)[0].strip()  # the README's trailing comments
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


def test_the_parser_finds_the_commands():
    text = (REPO / "README.md").read_text()
    commands = bash_commands(text)
    assert commands[0].startswith("pip install -e .") and any(c.startswith("python train.py") for c in commands)
    train = next(i for i, c in enumerate(commands) if c.startswith("python train.py --env"))
    uses = next(i for i, c in enumerate(commands) if "runs/orv_sac --grid" in c)
    assert train < uses  # a run is created before it is evaluated
    for old, _ in TINY:
        assert old in text, old
    assert readme_blocks(text, "python")


@pytest.mark.slow
def test_every_readme_command_runs_in_order_on_a_fresh_clone(tmp_path):
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "--quiet", str(REPO), str(clone)], check=True, timeout=300)
    text = (clone / "README.md").read_text()
    env = {**os.environ, "PYTHONPATH": str(clone)}
    ran = []
    for command in bash_commands(text):
        adapted = adapt(command)
        if adapted is None:
            continue
        argv = shlex.split(adapted)
        if argv[0] == "python":
            argv[0] = sys.executable
        proc = subprocess.run(argv, cwd=clone, env=env, capture_output=True, text=True, timeout=1800)
        assert proc.returncode == 0, f"{command}\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
        ran.append(command)
    script = "\n".join(readme_blocks(text, "python"))
    proc = subprocess.run([sys.executable, "-c", script], cwd=clone, env=env, capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (clone / "results" / "reproduction.md").is_file()  # --study paper writes to --out ...
    assert not subprocess.run(["git", "status", "--porcelain", "docs"], cwd=clone, capture_output=True,
                              text=True).stdout.strip()  # ... and leaves the tracked docs alone
    assert len(ran) >= 14 and any("rl_zoo3.enjoy" in c for c in ran)

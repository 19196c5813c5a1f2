"""What every benchmark records about the machine and the code it measured (shared by bench_*.py).

Run as scripts (``python benchmarks/bench_env.py``), the benchmarks find this
module next to them on ``sys.path``.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from orv_gym.atomic_files import atomic_write_text  # noqa: E402


def load_average() -> list[float]:
    """The 1, 5 and 15 minute load averages (empty where the platform has none)."""
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:
        return []


def source_fingerprint(folders: Sequence[str] = ("orv_gym",)) -> dict[str, Any]:
    """Which code was measured: git HEAD (read only), dirty files under ``folders``, hash of orv_gym/*.py."""
    info: dict[str, Any] = {}
    try:
        info["git_head"] = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--", *folders], cwd=REPO, capture_output=True, text=True
        ).stdout.split("\n")
        info["dirty_files"] = [line.strip() for line in dirty if line.strip()]
    except (OSError, subprocess.CalledProcessError):
        info["git_head"] = None
    digest = hashlib.sha256()
    for path in sorted((REPO / "orv_gym").rglob("*.py")):
        digest.update(path.relative_to(REPO).as_posix().encode())
        digest.update(path.read_bytes())
    info["orv_gym_sha256"] = digest.hexdigest()
    return info


def machine_info(**extra: Any) -> dict[str, Any]:
    """Platform, CPU model, usable cores, Python, the load now, then ``extra`` (library versions, the source)."""
    try:
        nproc = len(os.sched_getaffinity(0))
    except AttributeError:
        nproc = os.cpu_count()
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "platform": platform.platform(),
        "cpu": cpu,
        "nproc": nproc,
        "python": sys.version.split()[0],
        "load_average_start": load_average(),
        **extra,
    }


def write_json(path: Path, data: Any, allow_nan: bool = True) -> None:
    """A results file: ``data`` as indented JSON, written atomically (orv_gym.atomic_files)."""
    atomic_write_text(path, json.dumps(data, indent=2, allow_nan=allow_nan) + "\n")

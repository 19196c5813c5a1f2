"""What the `ray` extra costs to install: wall time, packages and disk, into an empty folder.

    python benchmarks/bench_install.py      # -> benchmarks/results/bench_install.json

Runs ``pip install --target EMPTY_DIR --no-cache-dir`` with the extra's
requirements as pyproject.toml declares them (so every dependency is
downloaded and installed, none taken from this environment), then counts the
top-level distributions and the bytes in the folder. Needs the package
registry; the folder is removed afterwards.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

from _common import REPO, machine_info, write_json

OUT = REPO / "benchmarks" / "results" / "bench_install.json"


def main() -> int:
    extras = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    requirements = list(extras["ray"])
    target = Path(tempfile.mkdtemp(prefix="orv_install_"))
    try:
        started = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-cache-dir",
                               "--target", str(target), *requirements], capture_output=True, text=True)
        wall = time.perf_counter() - started
        if proc.returncode != 0:
            print(proc.stderr[-2000:], file=sys.stderr)
            return 1
        dists = sorted(p.name for p in target.glob("*.dist-info"))
        size = sum(f.stat().st_size for f in target.rglob("*") if f.is_file())
    finally:
        shutil.rmtree(target, ignore_errors=True)
    data = {"machine": machine_info(), "requirements": requirements, "wall_s": round(wall, 1),
            "distributions": len(dists), "dist_info": dists, "megabytes": round(size / 1e6, 1)}
    write_json(OUT, data)
    print(f"{requirements}: {wall:.1f} s, {len(dists)} distributions, {size / 1e6:.0f} MB -> {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

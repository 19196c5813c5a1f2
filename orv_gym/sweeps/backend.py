"""Ray start-up for the sweeps: embedded local instance by default, or join a cluster.

Address resolution: ``--ray-address`` (``address`` here), else the
``RAY_ADDRESS`` environment variable, else a local Ray instance started in
this process (nothing to set up). A cluster is started with
``ray start --head`` on one machine and ``ray start --address=HEAD:6379`` on
the others; the run folders must then be on a file system every node sees.

An address that cannot be reached is a :class:`~orv_gym.sweeps.SweepError`
naming it (the command lines turn it into a one-line error, exit code 2)
before anything is written: ``host:port`` addresses are probed with a TCP
connection first, so a wrong address fails in seconds instead of Ray's
minute-long connection retries.
"""

from __future__ import annotations

import os
import socket
import sys
from pathlib import Path

from . import SweepError

PROBE_TIMEOUT_S = 3.0
# the folder that holds this orv_gym package: put first on the workers' path so that they run this
# checkout's code (an editable install elsewhere, or a worktree, would otherwise win)
PACKAGE_ROOT = str(Path(__file__).resolve().parents[2])


def resolve_address(address: str | None) -> str | None:
    """The flag, else RAY_ADDRESS, else None (embedded)."""
    address = (address or "").strip() or (os.environ.get("RAY_ADDRESS") or "").strip()
    return address or None


def _probe(address: str) -> None:
    """TCP-connect to host:port (or ray://host:port); raise SweepError if nothing answers."""
    if address == "auto" or address.startswith("local"):
        return
    target = address.split("://", 1)[-1]
    host, sep, port = target.rpartition(":")
    if not sep or not host:
        host, port = target, "6379"
    try:
        port_n = int(port)
    except ValueError:
        raise SweepError(f"--ray-address {address!r}: expected HOST:PORT (or ray://HOST:PORT, auto)") from None
    try:
        with socket.create_connection((host.strip("[]"), port_n), timeout=PROBE_TIMEOUT_S):
            pass
    except OSError as exc:
        raise SweepError(f"--ray-address {address!r}: cannot reach a Ray cluster there ({exc.strerror or exc})") \
            from None


def _runtime_env() -> dict:
    path = os.pathsep.join(p for p in (PACKAGE_ROOT, os.environ.get("PYTHONPATH", "")) if p)
    return {"env_vars": {"PYTHONPATH": path, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}}


def init(address: str | None = None, num_cpus: int | None = None, quiet: bool = True):
    """Start (or join) Ray once per process; return the ``ray`` module.

    If Ray is already initialised (a test fixture, a notebook) it is used as is.
    """
    address = resolve_address(address)
    if address is not None:
        _probe(address)  # before anything else: a wrong address is an error even if Ray already runs here
    import ray

    if ray.is_initialized():
        return ray
    kwargs = {"runtime_env": _runtime_env(), "log_to_driver": not quiet, "include_dashboard": False,
              "configure_logging": True, "logging_level": "ERROR"}
    if address is None:
        # "local": always a new embedded instance, never a cluster some earlier `ray start` left
        # behind in /tmp/ray (ray.init() with no address would try to join that one)
        kwargs["address"] = "local"
        kwargs["num_cpus"] = num_cpus or os.cpu_count() or 1
    else:
        kwargs["address"] = address
        kwargs.pop("include_dashboard")
    try:
        ray.init(**kwargs)
    except Exception as exc:  # noqa: BLE001 - Ray raises ConnectionError, RuntimeError, ValueError, ...
        text = " ".join(str(exc).split())[:300]
        where = f"--ray-address {address!r}" if address else "the embedded Ray instance"
        raise SweepError(f"{where}: Ray did not start: {text}") from None
    return ray


def cluster_cpus() -> int:
    import ray

    return max(1, int(ray.cluster_resources().get("CPU", 1)))


def shutdown() -> None:
    if "ray" in sys.modules:
        import ray

        if ray.is_initialized():
            ray.shutdown()

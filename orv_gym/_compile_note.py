"""A one-line note on stderr when the compiled model is about to be built from an empty (or stale) numba cache.

The first env of a process with a cold cache spends about 30 s of CPU time
in numba's compiler before its first step (``benchmarks/bench_coldstart.py``,
``cold.process_cpu_s``; longer in wall time on a busy machine); without a
word a user takes that for a hang. :func:`note_if_cold` prints the note once
per process, only when the step kernel has no usable cache entry, and never
fails (any surprise from numba's cache internals means: no note).
"""

from __future__ import annotations

import sys
from typing import Any

NOTE = ("orv_gym: compiling the simulation with numba (first use after installing or editing, about 30 s of one "
        "core, longer on a busy machine; cached for later runs; `python -m orv_gym.precompile` does it once) ...")
_state = {"done": False}


def cache_is_cold(method: int = 0) -> bool:
    """True when the env step kernel of fast-path loop ``method`` has no cache entry for this CPU and source."""
    try:
        from .envs import kernel

        dispatcher: Any = kernel.KERNELS[method].env_step  # numba's Dispatcher; its cache attributes are not typed
        if dispatcher.signatures:  # already compiled in this process
            return False
        cache = dispatcher._cache  # numba's FunctionCache
        index = cache._cache_file._load_index()  # {} when missing or when the source changed since
        codegen = dispatcher.targetctx.codegen()
        # an entry is usable for this CPU (name and features) and this closure's constants (the loop)
        return not any(key[1:] == cache._index_key(key[0], codegen)[1:] for key in index)
    except Exception:  # noqa: BLE001 - numba internals moved: say nothing rather than fail
        return False


def note_if_cold(stream=None, method: int = 0) -> bool:
    """Print :data:`NOTE` (once per process) if the cache of loop ``method`` is cold; True when printed."""
    if _state["done"]:
        return False
    _state["done"] = True
    if not cache_is_cold(method):
        return False
    print(NOTE, file=stream or sys.stderr, flush=True)
    return True

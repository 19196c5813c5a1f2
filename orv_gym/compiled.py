"""``@compiled``: numba's ``njit`` for every function of the compiled step, cached and without reference counting.

numba counts references to arrays (its runtime, NRT) so that the arrays a
compiled function allocates are freed when the last view of them goes. Each
view it makes and each array it hands to a callee that is not inlined then
costs an atomic increment and decrement, out of line. The step allocates
nothing (its buffers come from the env, ``envs/buffers.py``), so there the
counts are pure cost: compiling without them gives the same numbers bit for
bit (``tests/test_step_numerics.py``) for less time per control step
(``benchmarks/profile_step.py --nrt`` measures both; docs/performance.md).

A function compiled this way cannot allocate an array (numba refuses to
compile it), and numba compiles the callees of such a function the same way:
code in the step keeps its scratch in the buffers it is given. Two kinds of
compiled function use plain ``njit`` instead: those that allocate
(``model.system.stop_accelerations``, the reference solver's), and those that
return an array view (``integrate.rosenbrock.stage_views``,
``envs.kernel._field``), which numba would box wrongly for a caller in Python
without the counts; these are ``inline="always"``, so in the step they are
part of their caller and count nothing either (``tests/test_step_numerics.py``
calls one from Python).

``ORV_GYM_NUMBA_NRT=1`` in the environment compiles with reference counting,
for the comparison. numba's cache does not record the setting: give such a
process its own ``NUMBA_CACHE_DIR``.
"""

from __future__ import annotations

import os
from typing import Any

from numba import njit

NRT = os.environ.get("ORV_GYM_NUMBA_NRT", "") == "1"
OPTIONS: dict[str, Any] = {"cache": True, "_nrt": NRT}


def compiled(function: Any = None, **options: Any) -> Any:
    """``njit(cache=True)`` without numba's reference counting (see the module docstring); ``options`` as njit's."""
    merged = {**OPTIONS, **options}
    if function is None:
        return njit(**merged)
    return njit(**merged)(function)

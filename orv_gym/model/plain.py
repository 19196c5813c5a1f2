"""``plain(x)``: a constant passed to a compiled function as a plain value, so that numba compiles the callee once.

numba types a constant argument (``True``, ``0``, a module-level index such
as ``_W_S``) as a literal, and compiles the callee once per literal value: a
function called with ``True`` at one place and ``False`` at another is
compiled twice, and so is every function inlined into it. ``plain(True)``
is the same value typed as a plain ``bool`` (``int64`` for an int), so both
calls share one compiled version. Only where a literal would duplicate a
large compile: code that needs the literal (a branch pruned at compile time)
passes it as is.
"""

from __future__ import annotations

from numba import types
from numba.extending import overload

from ..compiled import OPTIONS


def plain(value):
    """``value`` itself (in compiled code: typed as a plain, non-literal value)."""
    return value


@overload(plain, jit_options=dict(OPTIONS))
def _plain_overload(value):
    # numba types an @overload's arguments without their literal values first (prefer_literal=False)
    if isinstance(value, types.Literal):
        return None

    def impl(value):
        return value

    return impl

"""The observation layout of ORVArm-v0 / MVSArm-v0: which entry holds what, and its bounds.

One table (:data:`FIELDS`) gives the order, the size and the bounds of every
entry; :class:`ObservationLayout` turns it into named indices and slices for
an env's settings (muscles, spools, preview length). The env builds its
observation space from it, and every reader of an observation (the baseline
policy, the evaluation's roll-out, the tests) looks entries up by name here
instead of counting offsets. The compiled writer
(:func:`orv_gym.envs.kernel.build_observation`) fills the same order; a test
checks the two agree. The scales (``ANGLE_SCALE``, ...) live with the kernel.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

#: name, size ("1", "preview", "units" or "spools"), low, high; in observation order
FIELDS: tuple[tuple[str, str, float, float], ...] = (
    ("reference", "1", -4.0, 4.0),  # reference angle / ANGLE_SCALE
    ("reference_rate", "1", -40.0, 40.0),  # reference rate / RATE_SCALE
    ("angle", "1", -4.0, 4.0),  # measured angle / ANGLE_SCALE
    ("rate", "1", -40.0, 40.0),  # angle rate / RATE_SCALE
    ("error", "1", -40.0, 40.0),  # reference - angle / ERROR_SCALE
    ("error_integral", "1", -1000.0, 1000.0),  # integral of the error / INTEGRAL_SCALE
    ("preview", "preview", -40.0, 40.0),  # reference preview, change from now / PREVIEW_SCALE
    ("task_initial", "1", -4.0, 4.0),  # initial angle of the reference / ANGLE_SCALE
    ("task_rise", "1", 0.0, 4.0),  # rise of the reference / ANGLE_SCALE
    ("task_period", "1", 0.0, 1000.0),  # period of the reference / PERIOD_SCALE
    ("task_mass", "1", 0.0, 100.0),  # nominal tip mass / MASS_SCALE
    ("supply", "1", 0.0, 5.0),  # supply pressure / nominal pre-charge
    ("pressures", "units", 0.0, 5.0),  # muscle pressures / nominal pre-charge
    ("spools", "spools", np.nan, np.nan),  # spool positions / rated stroke (bounds from the valve)
    ("recruitment", "1", 0.0, 1.0),  # the baseline's recruitment state k / n
    ("priming", "1", 0.0, 1.0),  # the baseline's priming flag
    ("phase", "1", 0.0, 1000.0),  # reference phase t / period (1 at the end of the rise)
)


@dataclass(frozen=True)
class ObservationLayout:
    """Named positions in the observation vector of an env with these settings."""

    n_units: int
    n_spools: int
    n_preview: int

    def _sizes(self) -> dict[str, int]:
        return {"1": 1, "preview": self.n_preview, "units": self.n_units, "spools": self.n_spools}

    @cached_property
    def slices(self) -> dict[str, slice]:
        """Every field as a slice, in observation order."""
        sizes, out, i = self._sizes(), {}, 0
        for name, size, _lo, _hi in FIELDS:
            out[name] = slice(i, i + sizes[size])
            i += sizes[size]
        return out

    def index(self, name: str) -> int:
        """The position of a one-entry field."""
        s = self.slices[name]
        if s.stop - s.start != 1:
            raise KeyError(f"observation field {name!r} has {s.stop - s.start} entries; use slices[{name!r}]")
        return s.start

    @property
    def size(self) -> int:
        return self.n_preview + self.n_units + self.n_spools + sum(1 for f in FIELDS if f[1] == "1")

    # the entries the readers use most
    @property
    def angle(self) -> int:
        return self.index("angle")

    @property
    def task(self) -> slice:
        """(initial angle, rise, period, tip mass), scaled."""
        return slice(self.index("task_initial"), self.index("task_mass") + 1)

    @property
    def supply(self) -> int:
        return self.index("supply")

    @property
    def pressures(self) -> slice:
        return self.slices["pressures"]

    @property
    def recruitment(self) -> int:
        return self.index("recruitment")

    @property
    def phase(self) -> int:
        return self.index("phase")

    def bounds(self, spool_low: float, spool_high: float) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) float32 bounds; the spool entries get ``spool_low`` .. ``spool_high`` (stroke units)."""
        sizes, lo, hi = self._sizes(), [], []
        for name, size, low, high in FIELDS:
            if name == "spools":
                low, high = spool_low, spool_high
            lo += [low] * sizes[size]
            hi += [high] * sizes[size]
        return np.asarray(lo, dtype=np.float32), np.asarray(hi, dtype=np.float32)

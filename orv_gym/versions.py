"""The registered versions of the envs' dynamics: what each ``-vN`` env id fixes.

Gymnasium's rule: a change that alters what an env does for the same seed and
actions bumps its version, and the old version stays registered unchanged, so
a result (a trained model, a table) stays reproducible under its id. What a
version fixes here is everything the dynamics rest on that a user does not
pass: the plant preset, the fast path's solver method, the baseline's design
settings (its ``k_th`` and law stay env kwargs) and where a rise is placed.
The env classes default to the latest version; ``CHANGELOG.md`` says what
each version changed.
"""

from __future__ import annotations

from dataclasses import dataclass

from .params import ControllerParams, controller_v0
from .tasks import BENCHMARK_MASS_RANGE_KG, DEFAULT_RISE_PLACEMENT, STUDY_MASS_RANGE_KG


@dataclass(frozen=True)
class DynamicsVersion:
    """What one registered version of ``ORVArm`` / ``MVSArm`` fixes."""

    name: str
    preset_name: str  # the plant, a name of orv_gym.params.PRESETS
    solver_method: str  # the fast path's loop, a name of orv_gym.params.SOLVER_METHODS
    solver_substeps: int  # its largest substep is the control period over this
    controller: ControllerParams  # the baseline's design settings (k_th and law: env kwargs)
    rise_placement: str  # where a task's rise is placed, a key of orv_gym.tasks.RISE_PLACEMENTS
    mass_range_kg: tuple[float, float]  # the default task distribution's tip masses (the benchmark task)
    summary: str

    def baseline_settings(self, kth: float, law: str) -> ControllerParams:
        """This version's baseline design with an env's ``k_th`` and law."""
        from dataclasses import replace

        return replace(self.controller, kth=kth, law=law)


VERSIONS: dict[str, DynamicsVersion] = {
    "v0": DynamicsVersion(
        name="v0", preset_name="v0", solver_method="ros2", solver_substeps=4, controller=controller_v0(),
        rise_placement="end_at_0",
        mass_range_kg=BENCHMARK_MASS_RANGE_KG,
        summary="the first release: rises ending at 0 deg, dp_N = 40 MPa, x_b0 = 14 mm, the ROS2 solver",
    ),
    "v1": DynamicsVersion(
        name="v1", preset_name="default", solver_method="exact_spool", solver_substeps=6, controller=ControllerParams(),
        rise_placement=DEFAULT_RISE_PLACEMENT, mass_range_kg=STUDY_MASS_RANGE_KG,
        summary=("rises from -20 deg over the study's 1.0-2.2 kg (docs/model.md section 11), "
                 "the exact-spool solver at 6 substeps"),
    ),
}
LATEST_VERSION = "v1"


def env_id(valve: str, version: str = LATEST_VERSION) -> str:
    """The registered id of ``valve``'s env (``"orv"`` / ``"mvs"``) at ``version``."""
    if version not in VERSIONS:
        raise ValueError(f"unknown env version {version!r}; known: {sorted(VERSIONS)}")
    if valve not in ("orv", "mvs"):
        raise ValueError(f"unknown valve {valve!r}; known: ['mvs', 'orv']")
    return f"orv_gym/{valve.upper()}Arm-{version}"


def parse_env_id(text: str) -> tuple[str, str]:
    """(valve, version) of a registered env id (with or without the ``orv_gym:`` module prefix)."""
    name = str(text).split(":", 1)[1] if str(text).startswith("orv_gym:") else str(text)
    for version in VERSIONS:
        for valve in ("orv", "mvs"):
            if name == env_id(valve, version):
                return valve, version
    known = sorted(env_id(v, n) for n in VERSIONS for v in ("orv", "mvs"))
    raise ValueError(f"env id {text!r} is not one of {known}")

"""The documentation shared by both environments' docstrings (kept in one place).

The docstrings are Markdown, in Gymnasium's style; the documentation site renders them as the environments'
reference pages (``docs/environments/``), so what ``help(orv_gym.envs.ORVArmEnv)`` says is what the site says.
"""

from ..versions import LATEST_VERSION, VERSIONS, env_id

COMMON = """
    ## Description

    A 1-DOF arm (pulley, 1 m arm, tip mass) is lifted by a bundle of `units`
    hydraulic McKibben muscles recruited in order, like motor units. The task is
    the study's: track a half-cosine rise of `dtheta` degrees in `period` seconds
    starting at -20 deg (the study's reference case: -20 to 0 deg; `rise_placement`),
    with the tip mass `mass`. Each episode draws its task uniformly from the
    configured ranges. The default is the benchmark task, the study's own
    ranges: 20..45 deg, 1.0..2.2 kg, 0.5 s, in most of whose episodes muscle 2
    must be recruited (`benchmarks/task_distribution.py`), because recruitment
    is the system's defining difficulty. The `-v0` envs place every rise to end
    at 0 deg and draw 1.4..2.2 kg (`orv_gym.versions`). The physics (ideal muscles with slack and
    de-slacking, spool valves with hysteresis and end stops, accumulator,
    motor-pump and relief valve) is `docs/model.md`; it is integrated at full
    fidelity every `control_dt` (1 ms) by the same compiled solver that
    `orv-simulate` uses.

    ## Action Space

    `Box(-1, 1, (k,), float32)`, scaled inside the env, by `action_mode`:

    | action_mode | k | meaning |
    |---|---|---|
    | `"direct"` | ORV: 1, MVS: `units` | the valve input(s), -1..1 mapped linearly onto the input range (ORV `[-10, 10 (2n-1)]` V, MVS `[-10, 10]` V per valve) |
    | `"residual"` | as direct | added to the baseline controller's command, times `residual_scale_v` (default 2 V); a zero action is the baseline |
    | `"threshold"` | 1 | the baseline's priming threshold `k_th`, -1..1 mapped onto `[0.4, 1]` |

    Finite out-of-range actions are clipped; a wrong shape, NaN or inf raises
    `ValueError`. With `agent_dt` a multiple of `control_dt`, one `step` holds
    the action for `agent_dt / control_dt` control periods while the physics
    (and, in the residual and threshold modes, the baseline) run every
    `control_dt` underneath.

    ## Observation Space

    `Box(float32)` of `6 + P + 4 + 1 + units + n_spools + 3` entries, each scaled
    to order 1 (P = len(preview_s), 4 by default; n_spools = 1 for the ORV,
    `units` for the MVS):

    | index | observation | scale |
    |---|---|---|
    | 0, 1 | reference angle, reference rate | pi/4 rad, 2.5 rad/s |
    | 2, 3 | arm angle (sensor), arm rate | pi/4 rad, 2.5 rad/s |
    | 4, 5 | error `theta_ref - theta`, its time integral | 0.1 rad, 0.01 rad s |
    | 6 .. 6+P-1 | reference preview: `theta_ref(t + d) - theta_ref(t)` for `d` in `preview_s` | 0.1 rad |
    | next 4 | the task: the reference's initial angle, rise, period (known in advance) and the nominal tip mass | pi/4, pi/4, 0.5 s, 2.2 kg |
    | next 1 | supply pressure (sensor) | nominal pre-charge |
    | next `units` | muscle pressures (sensors) | nominal pre-charge |
    | next n_spools | spool position(s) | rated stroke |
    | last 3 | baseline recruitment state k / units, priming flag, reference phase t / period | - |

    Values are clipped into the (finite) bounds. Sensor noise (`obs_noise`)
    applies to the angle and pressure entries and to what the baseline reads.
    In code, look entries up by name rather than by index:
    `env.unwrapped.obs_layout` (`orv_gym.envs.observation.ObservationLayout`,
    e.g. `obs[layout.supply]`, `obs[layout.pressures]`) is the one definition
    of this table's order and bounds.

    ## Rewards

    `r = -(reward_tracking * int |theta_ref - theta| dt + reward_energy * E_supply)`
    over the step, with the integral by the trapezoidal rule on the control grid
    (so the sum over an episode is `reward_tracking * IAE`, the study's metric)
    and `E_supply` the hydraulic energy drawn from the supply (J). Defaults:
    100 per rad s, 1e-3 per J. A physical failure costs `reward_failure` (1) more.

    ## Starting State

    The arm at rest at the task's initial angle in static equilibrium: muscle 1
    (or the lowest recruitment state that can) holds it, the other muscles are
    taut at zero pressure, the accumulator is full at its pre-charge and the pump
    runs in steady state (`orv_gym.model.initial.initial_state`).

    ## Episode End

    * Termination: a physical failure only: the bundle leaves the ideal
      muscle's valid strain window, or the state stops being finite.
    * Truncation: the end of the reference (`period + hold_s`), by the env
      itself. The registered `max_episode_steps` is 500 (the default 0.5 s at
      1 ms). For longer episodes (a longer `period_s`, a `hold_s`, a smaller
      `control_dt`) pass `max_episode_steps=N` (or -1) to `gym.make`: the
      registered TimeLimit would cut them, and since Gymnasium 1.0 an env cannot
      see the TimeLimit around it to warn you.

    ## Arguments

    `gym.make("@ORV_ID@", **kwargs)` / `"@MVS_ID@"`, keyword arguments:

    * `version` ("v1"): the dynamics version (`orv_gym.versions`: the plant preset, the solver, the
      baseline's design, the rise placement and the default masses); the `-v0` ids set "v0".
    * `units` (2): number of muscles, 2..16.
    * `preset_name` (the version's: "default" for v1), `overrides` (dict of dotted parameter names, e.g.
      `{"valve.nominal_flow_m3_s": 5e-4}`): the plant (see `orv_gym.params`).
    * `control_dt` (1e-3 s), `agent_dt` (= control_dt): physics/controller period and agent period.
    * `dtheta_deg` ((20, 45)), `mass_kg` ((1.0, 2.2); v0: (1.4, 2.2)), `period_s` (0.5), each a value or a
      (low, high) range sampled per episode; `hold_s` (0): time held at the top;
      `rise_placement` ("start_at_-20"; v0: "end_at_0"): where each rise starts or ends.
      `reset(options={"dtheta_deg": ..., "mass_kg": ..., "period_s": ...})` fixes them for one episode.
    * `kth` (1.0): the baseline's priming threshold (residual mode; initial value in threshold mode).
      `kth="table"` (residual mode only): each episode's threshold is the shipped per-task table's pick
      for its task (`docs/results/yardsticks/kth_table_<valve>_n<units>.npz`, `orv_gym.yardsticks.table`),
      so a zero action is the table; `env.unwrapped.episode_kth` is the episode's threshold.
    * `controller` ("corrected" | "study"): the baseline law under the residual and threshold
      modes and `BaselinePolicy`: the corrected law (default; docs/model.md, section 7) or the
      study's printed law unchanged.
    * `action_mode` ("direct" | "residual" | "threshold"), `residual_scale_v` (2.0 V).
    * `reward_tracking` (100), `reward_energy` (1e-3), `reward_failure` (1.0).
    * `obs_noise` ({"angle_rad": std, "pressure_pa": std}), Gaussian, from `np_random`.
    * `randomize` (dict name -> (low, high) factor on the nominal value, drawn per episode
      from `np_random`): `tip_mass`, `precharge_pressure`, `bulk_modulus`, `nominal_flow`.
      The baseline keeps the nominal model (model error).
    * `preview_s` ((0.01, 0.02, 0.05, 0.1)): reference preview horizons.
    * `faults` (None): a dict or a scenario name (`orv_gym.envs.faults.NAMED_SCENARIOS`):
      a failed muscle (`{"muscle": {"unit": k, "kind": "leak" | "burst", "size": 0.05,
      "onset_s": t or (lo, hi), "skip": bool}}`; `skip` makes the MVS baseline vent the
      failed unit and recruit the next in its place, the ORV cannot skip), `sensor_bias`
      (`{"angle_rad": b, "pressure_pa": b}`), `supply_droop` (pre-charge factor), `payload`
      (`{"factor": f, "time_s": t}`: the tip mass steps mid-episode), `valve`
      (`{"flow_factor": f, "hysteresis_factor": f}`). Values or (low, high) ranges drawn
      per episode from `np_random`; all off by default. See `orv_gym/envs/faults.py`.
    * `solver_substeps`, `solver_tolerance` (1.0), `solver_method` (the version's: "exact_spool" with 6
      substeps for `-v1`, exact spools and port-edge substeps; "ros2" with 4 for `-v0`): the fast solver
      (docs/model.md §9).
    * `render_mode` (None | "rgb_array" | "human"), `render_fps` (50): one frame per agent step,
      played at `metadata["render_fps"] = render_fps` (what `RecordVideo` writes), so a video runs
      at `render_fps * agent_dt` x real time: 0.05 x at the default 1 ms (a 0.5 s episode is 10 s
      of video), 0.25 x at 5 ms; `render_fps=1/agent_dt` is real time. A frame costs about 4-7.5 ms
      (`benchmarks/bench_render.py`).

    The arguments are checked once, when the env is made: a bad value raises `ValueError`
    naming the setting and the value, an unknown keyword `TypeError`. The checked arguments
    are `env.unwrapped.config`, a frozen `orv_gym.envs.config.EnvConfig` with one field per
    argument (and `valve_type`), each resolved: the version's defaults filled in, `agent_dt`
    the whole number of control periods the env runs, the task ranges and `randomize`
    entries `(low, high)` tuples. `gym.make(config.env_id, **config.as_kwargs())` makes the
    same env again.

    ## Vectorized

    * `gym.make_vec(id, num_envs=N, **kwargs)` (vectorization mode `"vector_entry_point"`, the
      default): the batched `orv_gym.envs.vector` env, every arm in one compiled call. It takes
      the env keyword arguments above and `autoreset_mode=` ("NextStep" default, "SameStep") and
      `max_episode_steps=` as plain keyword arguments; Gymnasium refuses `vector_kwargs` and
      `wrappers` for it.
    * `gym.make_vec(id, num_envs=N, vectorization_mode="sync", vector_kwargs={"autoreset_mode":
      ...}, wrappers=[...], **kwargs)` (or `"async"`): Gymnasium's `SyncVectorEnv` /
      `AsyncVectorEnv` of `gym.make(id, **kwargs)` envs, each wrapped by `wrappers`.

    ## Info

    Every `reset` and every `step` returns the same keys, in the same order,
    each always of the same numpy type: `np.float64`, `np.int64` or `np.bool_`
    scalars and float64 arrays of a fixed shape (`orv_gym.envs.INFO_KEYS` lists
    them; `orv_gym/envs/info.py`). So TorchRL's `auto_register_info_dict()` and
    the vector envs batch every entry. The per-step entries, at the instant the
    call returns (after a reset: that of the initial state, with the per-step
    sums 0):

    | key | type | meaning |
    |---|---|---|
    | `time_s` | float64 | time since the start of the episode (s) |
    | `angle_rad`, `rate_rad_s` | float64 | arm angle (rad) and rate (rad/s), true values |
    | `reference_rad`, `error_rad` | float64 | reference angle, `reference - angle` (rad) |
    | `supply_pressure_pa` | float64 | supply pressure (Pa), true value |
    | `muscle_pressures_pa` | float64 (units,) | muscle pressures (Pa), true values |
    | `spool_m` | float64 (n_spools,) | spool position(s) (m) |
    | `valve_command_v` | float64 (n_spools,) | valve input(s) applied in the last control period (V) |
    | `recruitment_state` | int64 | the baseline's recruitment state k, as of its last control update (the observation's entry is the returned instant's) |
    | `priming` | bool | the baseline's priming flag, as of the same update |
    | `kth` | float64 | the baseline's priming threshold in force |
    | `step_iae_rad_s` | float64 | the step's `int abs(theta_ref - theta) dt` (rad s) |
    | `work_j`, `energy_in_j`, `energy_supply_j` | float64 | the step's mechanical work, the spec's E_in and the supply energy (J) |
    | `control_steps` | int64 | control periods the step ran (0 after a reset) |
    | `status_code` | int64 | 0 `"ok"`, 1 `"muscle_strain_out_of_range"`, 2 `"non_finite_state"` (a non-zero code terminates); the name is `orv_gym.envs.STATUS_NAMES[code]` or `status_name(code)`; 0 after a reset |

    The episode's draws, the same at its reset and at every one of its steps
    (`orv_gym.envs.info.task_from_info(info)` gives the task as a dict):

    | key | type | meaning (value when not configured) |
    |---|---|---|
    | `task_dtheta_deg`, `task_mass_kg`, `task_period_s`, `task_hold_s` | float64 | the task: rise (deg), tip mass (kg), rise period and hold (s) |
    | `randomization_tip_mass`, `randomization_precharge_pressure`, `randomization_bulk_modulus`, `randomization_nominal_flow` | float64 | the `randomize` factor drawn for the plant (1.0) |
    | `fault_muscle_unit` | int64 | the failed muscle, 1-based (0: none) |
    | `fault_muscle_kind` | int64 | index into `orv_gym.envs.MUSCLE_FAULT_KINDS` = ("none", "leak", "burst") (0) |
    | `fault_muscle_onset_s` | float64 | when the muscle fault starts (s) (inf: never) |
    | `fault_muscle_skip` | bool | the MVS baseline takes the failed unit out of its order (False; always False on the ORV, which cannot skip) |
    | `fault_angle_bias_rad`, `fault_pressure_bias_pa` | float64 | the sensor biases (0.0) |
    | `fault_supply_droop` | float64 | the pre-charge factor (1.0) |
    | `fault_valve_flow_factor`, `fault_valve_hysteresis_factor` | float64 | the degraded valve's factors (1.0) |
    | `fault_payload_factor`, `fault_payload_time_s` | float64 | the tip-mass step: factor (1.0) and time (inf: never) |

    The "never" times are +inf, not NaN: NaN equals nothing, itself included,
    so Gymnasium's env checker would find two identical infos different.

    The batched env (`gym.make_vec`) returns Gymnasium's batch of these: one
    array per key with a first axis of `num_envs` and the same dtype (a
    `bool` array for `priming` and `fault_muscle_skip`), each with its `_key`
    mask, every row filled (a row reset in the call holds the reset's info).
    Gymnasium's own `SyncVectorEnv` / `AsyncVectorEnv` batch an `np.bool_` into
    an object array (they type arrays for `np.number`s only); TorchRL stacks
    those into bool tensors.
"""


def version_history() -> str:
    """The Version History section: one line per registered version (orv_gym.versions), latest last."""
    lines = ["", "    ## Version History", "",
             "    Every version stays registered unchanged; what each one changed is in `CHANGELOG.md`.", ""]
    for name, version in VERSIONS.items():
        latest = " (the latest, the env classes' default)" if name == LATEST_VERSION else ""
        lines.append(f"    * {name}{latest}: {version.summary}.")
    return "\n".join(lines) + "\n"


def env_docstring(intro: str) -> str:
    """An env class's docstring: its own ``intro`` (title and valve), the shared sections, the version history."""
    ids = {"@ORV_ID@": env_id("orv"), "@MVS_ID@": env_id("mvs")}
    text = intro + COMMON + version_history()
    for token, value in ids.items():
        text = text.replace(token, value)
    return text

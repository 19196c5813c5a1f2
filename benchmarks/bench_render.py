"""Cost of rendering (``render_mode="rgb_array"``) and what a recorded episode becomes as a video.

    python benchmarks/bench_render.py          # -> benchmarks/results/bench_render.json
    python benchmarks/bench_render.py --quick
    python benchmarks/bench_render.py --sections draw   # rerun one section, keep the other from the file

Two sections:

* ``env``: per env id at the default 1 ms agent period and at 5 ms, the step
  cost without rendering, the step + ``render()`` cost per frame (one frame per
  agent step, what ``gymnasium.wrappers.RecordVideo`` asks for), and from the
  frame count of one 0.5 s episode and ``metadata["render_fps"]`` the video's
  length and its playback speed (video seconds per simulated second). The
  medians of ``repeats`` timed episodes are stored (``results``).
* ``draw``: the frame renderer alone (``orv_gym.envs.rendering.ArmRenderer.draw``,
  no env around it) per valve and bundle size, at the start state of a -20 deg
  arm: the median over ``repeats`` of the mean of ``DRAW_FRAMES`` frames (``draw``).

The load average is recorded before each section and at the end.
"""

from __future__ import annotations

import argparse
import gc
import math
import statistics
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from _common import REPO, load_average, machine_info, source_fingerprint, write_json

import orv_gym

gym.register_envs(orv_gym)

SECTIONS = ("env", "draw")
# the JSON keys each section writes (a section not rerun keeps them from the previous file)
SECTION_KEYS = {"env": ("env_load_average_before", "results"), "draw": ("draw_load_average_before", "draw")}
# the renderer's cases: (valve, muscles per bundle)
DRAW_CASES = (("orv", 2), ("orv", 3), ("mvs", 2), ("mvs", 3))
DRAW_FRAMES = 50  # frames per timed repeat


def episode(env, render: bool) -> tuple[float, int]:
    env.reset(seed=0, options={"dtheta_deg": 30.0, "mass_kg": 1.8})
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    steps, done = 0, False
    if render:
        env.render()  # the first frame, as RecordVideo takes it after reset
    gc.disable()
    t0 = time.perf_counter()
    while not done:
        _, _, terminated, truncated, _ = env.step(zero)
        if render:
            env.render()
        steps += 1
        done = terminated or truncated
    elapsed = time.perf_counter() - t0
    gc.enable()
    return elapsed, steps


def measure(env_id: str, agent_dt: float, repeats: int) -> dict:
    out: dict = {"env_id": env_id, "agent_dt": agent_dt}
    for render in (False, True):
        env = gym.make(env_id, action_mode="residual", agent_dt=agent_dt,
                       render_mode="rgb_array" if render else None)
        episode(env, render)  # warm-up (compile / cache load, fonts, background image)
        times, steps = [], 0
        for _ in range(repeats):
            t, steps = episode(env, render)
            times.append(t)
        per_step = statistics.median(times) / steps
        out["frames_per_episode" if render else "steps_per_episode"] = steps + (1 if render else 0)
        out["render_fps"] = env.metadata["render_fps"]
        out["us_per_step_with_render" if render else "us_per_step"] = round(per_step * 1e6, 2)
        env.close()
    out["render_us_per_frame"] = round(out["us_per_step_with_render"] - out["us_per_step"], 2)
    out["video_s_per_episode"] = round(out["frames_per_episode"] / out["render_fps"], 3)
    out["playback_speed_x_real_time"] = round(out["render_fps"] * agent_dt, 4)
    return out


def measure_draw(valve: str, n_units: int, repeats: int) -> dict:
    """``ArmRenderer.draw``'s cost per frame for one plant, the reference moving between frames."""
    import numpy as np

    from orv_gym.envs.rendering import ArmRenderer
    from orv_gym.model.initial import initial_state
    from orv_gym.params import preset

    params = preset("default", valve_type=valve, n_units=n_units)
    y, _ = initial_state(params, math.radians(-20.0))
    task = np.array([math.radians(-30.0), math.radians(30.0), 0.5, 0.5])
    renderer = ArmRenderer(params)
    renderer.draw(y, params, task, 0.0)  # warm-up: fonts, the background image, the caches
    per_frame = []
    for _ in range(repeats):
        gc.disable()
        t0 = time.perf_counter()
        for k in range(DRAW_FRAMES):
            renderer.draw(y, params, task, 0.01 * k)
        per_frame.append((time.perf_counter() - t0) / DRAW_FRAMES)
        gc.enable()
    return {"valve": valve, "n_units": n_units, "frames_per_repeat": DRAW_FRAMES,
            "draw_ms_per_frame": round(statistics.median(per_frame) * 1e3, 3),
            "draw_ms_per_frame_repeats": [round(t * 1e3, 3) for t in per_frame]}


def merge_previous(data: dict, out: Path, sections: list[str]) -> list[str]:
    """Copy the sections not run now from the previous result file (if any) into ``data``; the ones copied."""
    if not out.exists():
        return []
    import json

    old = json.loads(out.read_text())
    kept = [name for name in SECTION_KEYS if name not in sections and any(k in old for k in SECTION_KEYS[name])]
    for name in kept:
        data.update({k: old[k] for k in SECTION_KEYS[name] if k in old})
    if kept:
        data["kept_sections_machine"] = old.get("machine")
        data["kept_sections_repeats"] = old.get("repeats")
    return kept


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="1 repeat instead of 3")
    p.add_argument("--out", default=str(REPO / "benchmarks" / "results" / "bench_render.json"))
    p.add_argument("--sections", nargs="+", choices=SECTIONS, default=list(SECTIONS),
                   help="sections to run (default: all); the others are kept from --out")
    args = p.parse_args()
    repeats = 1 if args.quick else 3
    data: dict = {"machine": machine_info(source=source_fingerprint()), "repeats": repeats}
    if "env" in args.sections:
        data["env_load_average_before"] = load_average()
        data["results"] = []
        for env_id in orv_gym.ENV_IDS.values():
            for agent_dt in (0.001, 0.005):
                row = measure(env_id, agent_dt, repeats)
                data["results"].append(row)
                print(row)
    if "draw" in args.sections:
        data["draw_load_average_before"] = load_average()
        data["draw"] = []
        for valve, n_units in DRAW_CASES:
            row = measure_draw(valve, n_units, repeats)
            data["draw"].append(row)
            print(f"{valve} n={n_units}: draw {row['draw_ms_per_frame']:.2f} ms per frame")
    data["machine"]["load_average_end"] = load_average()
    kept = merge_previous(data, Path(args.out), args.sections)
    if kept:
        data["kept_sections"] = kept  # their machine and load averages are the previous run's
    write_json(Path(args.out), data)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

"""Cost of rendering (``render_mode="rgb_array"``) and what a recorded episode becomes as a video.

    python benchmarks/bench_render.py          # -> benchmarks/results/bench_render.json
    python benchmarks/bench_render.py --quick

Measures, per env id at the default 1 ms agent period and at 5 ms: the step
cost without rendering, the step + ``render()`` cost per frame (one frame per
agent step, what ``gymnasium.wrappers.RecordVideo`` asks for), and from the
frame count of one 0.5 s episode and ``metadata["render_fps"]`` the video's
length and its playback speed (video seconds per simulated second). The
medians of ``repeats`` timed episodes are stored with the load average.
"""

from __future__ import annotations

import argparse
import gc
import statistics
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from _common import REPO, machine_info, source_fingerprint, write_json

import orv_gym

gym.register_envs(orv_gym)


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


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="1 repeat instead of 3")
    p.add_argument("--out", default=str(REPO / "benchmarks" / "results" / "bench_render.json"))
    args = p.parse_args()
    repeats = 1 if args.quick else 3
    data = {"machine": machine_info(source=source_fingerprint()), "repeats": repeats, "results": []}
    for env_id in orv_gym.ENV_IDS.values():
        for agent_dt in (0.001, 0.005):
            row = measure(env_id, agent_dt, repeats)
            data["results"].append(row)
            print(row)
    data["machine"]["load_average_end"] = list(__import__("os").getloadavg())
    write_json(Path(args.out), data)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

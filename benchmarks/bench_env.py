"""Env speed over a dozen fields: steps/s with three cameras (median and slowest field, with their corn's
triangle counts) against a bare loop replaying the same episode on each field's own model (and the env
without the cameras' frustum culling against it: the same drawing work, so the ratio is the env's own
overhead), with the corn's level of detail at `LOD_DISTANCE`, and as the env was before
culling and single-threaded rasterisation (llvmpipe's worker threads, no culling; measured in a child
process, since Mesa reads ``LP_NUM_THREADS`` once); reset time; memory.

    python -m benchmarks.bench_env [--before]

``--before`` measures only that former configuration and prints its figures as one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from lerobot_rowturn.constants import CAMERAS
from lerobot_rowturn.sim.env import CornRowTurnEnv
from lerobot_rowturn.sim.render import HIDDEN_GROUPS
from lerobot_rowturn.sim.robot import wheel_speeds

STEPS = 150
WARM_UP = 5
PASSES = 2
"""Each rate is the best of this many passes over the same episode."""
FIELDS = 12
"""Default-preset fields (seeds 0..11) the step rate is measured over: their corn differs several-fold."""
LOD_DISTANCE = 2.0
"""The corn level of detail measured beside full detail (`CornRowTurnEnv` ``corn_lod_distance``)."""
LARGE_IMAGE, LARGE_FIELDS = (240, 320), 3
"""The paper's camera size, measured on the first fields only."""


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _commands(env: CornRowTurnEnv, seed: int) -> np.ndarray:
    """The episode's commands, warm-up first: a forward speed and a yaw rate drawn per step."""
    rng = np.random.default_rng(seed)
    n = WARM_UP + STEPS
    commands = np.column_stack([rng.uniform(0.2, 0.6, n), rng.uniform(-2, 2, n)]).astype(np.float32)
    return np.clip(commands, env.action_space.low, env.action_space.high)


def _start(env: CornRowTurnEnv, seed: int) -> np.ndarray:
    """Reset to ``seed`` and step the warm-up commands; returns the commands to time."""
    commands = _commands(env, seed)
    env.reset(seed=seed)
    for a in commands[:WARM_UP]:
        env.step(a)
    return commands[WARM_UP:]


def env_steps_per_s(env: CornRowTurnEnv, seed: int) -> float:
    commands = _start(env, seed)
    t = time.perf_counter()
    for a in commands:
        env.step(a)  # an episode that ends early keeps stepping its final state: same work per step
    return STEPS / (time.perf_counter() - t)


def best_env_steps_per_s(env: CornRowTurnEnv, seed: int) -> float:
    return max(env_steps_per_s(env, seed) for _ in range(PASSES))


def bare_steps_per_s(env: CornRowTurnEnv, seed: int) -> float:
    """The episode of `env_steps_per_s`, replayed bare on the env's own compiled model: the same commands
    as wheel speeds, `mujoco.mj_step`, and `mujoco.Renderer` on the three cameras."""
    import mujoco  # after lerobot_rowturn, which selects headless EGL

    commands = _start(env, seed)
    model, data = env.world.model, env.data
    h, w = env.image_size
    renderer = mujoco.Renderer(model, h, w)
    option = mujoco.MjvOption()
    for group in HIDDEN_GROUPS:
        option.geomgroup[group] = 0
    substeps = round(env.control_dt / model.opt.timestep)
    t = time.perf_counter()
    for v, omega in commands:
        data.ctrl[:] = wheel_speeds(v, omega)
        mujoco.mj_step(model, data, nstep=substeps)
        for cam in CAMERAS:
            renderer.update_scene(data, camera=cam, scene_option=option)
            renderer.render()
    rate = STEPS / (time.perf_counter() - t)
    renderer.close()
    return rate


def corn_triangles(env: CornRowTurnEnv) -> int:
    """Triangles of the field's corn (the robot has none), at full detail."""
    return int(env.world.model.mesh_facenum.sum())


def before() -> dict[str, list[float]]:
    """The former configuration's step rates per field (this process's ``LP_NUM_THREADS`` as set)."""
    env = CornRowTurnEnv(frustum_culling=False)
    large = CornRowTurnEnv(image_height=LARGE_IMAGE[0], image_width=LARGE_IMAGE[1], frustum_culling=False)
    rates = {
        "env": [best_env_steps_per_s(env, seed) for seed in range(FIELDS)],
        "240x320": [best_env_steps_per_s(large, seed) for seed in range(LARGE_FIELDS)],
    }
    env.close()
    large.close()
    return rates


def _before_in_child() -> dict[str, list[float]]:
    """`before` in a child process whose llvmpipe rasterises with a worker thread per CPU (its default)."""
    child_env = {**os.environ, "LP_NUM_THREADS": str(os.cpu_count() or 1)}
    out = subprocess.run(
        [sys.executable, "-m", "benchmarks.bench_env", "--before"],
        env=child_env,
        cwd=Path(__file__).resolve().parents[1],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--before", action="store_true", help="measure only the former configuration; print one JSON line"
    )
    if parser.parse_args(argv).before:
        rates = before()
        print(json.dumps(rates))
        return {}
    env = CornRowTurnEnv()
    unculled = CornRowTurnEnv(frustum_culling=False)
    lod = CornRowTurnEnv(corn_lod_distance=LOD_DISTANCE)
    fields = []
    for seed in range(FIELDS):  # interleaved per field, so that all see the same load; best of the passes
        passes = [
            {
                "env": env_steps_per_s(env, seed),
                "bare": bare_steps_per_s(env, seed),
                "unculled": env_steps_per_s(unculled, seed),
                "lod": env_steps_per_s(lod, seed),
            }
            for _ in range(PASSES)
        ]
        best = {k: max(p[k] for p in passes) for k in passes[0]}
        fields.append({"seed": seed, "triangles": corn_triangles(env), **best})
    unculled.close()
    lod.close()
    former = _before_in_child()
    large = CornRowTurnEnv(image_height=LARGE_IMAGE[0], image_width=LARGE_IMAGE[1])
    large_rates = [best_env_steps_per_s(large, seed) for seed in range(LARGE_FIELDS)]
    large.close()
    env_rates = np.array([f["env"] for f in fields])
    former_rates = np.array(former["env"])
    ratios = np.array([f["env"] / f["bare"] for f in fields])
    overheads = np.array([f["unculled"] / f["bare"] for f in fields])  # the same drawing work
    slowest, median = fields[int(np.argmin(env_rates))], fields[int(np.argsort(env_rates)[FIELDS // 2])]
    for f, was in zip(fields, former_rates, strict=True):
        print(
            f"  field {f['seed']:2d}: {f['triangles']:6d} corn triangles,"
            f" env {f['env']:6.1f} steps/s, bare loop {f['bare']:6.1f}, without culling {f['unculled']:6.1f},"
            f" level of detail at {LOD_DISTANCE:g} m {f['lod']:6.1f}, before {was:6.1f}"
        )
    resets = []
    for seed in range(20):
        t = time.perf_counter()
        env.reset(seed=100 + seed)
        resets.append(time.perf_counter() - t)
    for seed in range(30):  # let the allocator reach its working set
        env.reset(seed=500 + seed)
    rss0 = _rss_mb()
    for seed in range(200):
        env.reset(seed=1000 + seed)
    rss1 = _rss_mb()
    env.close()
    result = {
        "env_steps_per_s": round(float(np.median(env_rates)), 1),
        "env_steps_per_s_slowest": round(float(env_rates.min()), 1),
        "triangles_median_field": median["triangles"],
        "triangles_slowest_field": slowest["triangles"],
        "before_steps_per_s": round(float(np.median(former_rates)), 1),
        "before_steps_per_s_slowest": round(float(former_rates.min()), 1),
        "slowest_over_before_median": round(float(env_rates.min() / np.median(former_rates)), 3),
        "env_over_before": round(float(np.median(env_rates / former_rates)), 3),
        "culling_speedup": round(float(np.median([f["env"] / f["unculled"] for f in fields])), 3),
        "lod_steps_per_s": round(float(np.median([f["lod"] for f in fields])), 1),
        "lod_steps_per_s_slowest": round(float(min(f["lod"] for f in fields)), 1),
        "lod_over_full_detail": round(float(np.median([f["lod"] / f["env"] for f in fields])), 3),
        "env_steps_per_s_first_fields": round(float(np.median(env_rates[:LARGE_FIELDS])), 1),
        "env_steps_per_s_240x320_first_fields": round(float(np.median(large_rates)), 1),
        "before_steps_per_s_240x320_first_fields": round(float(np.median(former["240x320"])), 1),
        "bare_steps_per_s": round(float(np.median([f["bare"] for f in fields])), 1),
        "env_over_bare": round(float(np.median(ratios)), 3),
        "env_over_bare_min": round(float(ratios.min()), 3),
        "unculled_over_bare": round(float(np.median(overheads)), 3),
        "unculled_over_bare_min": round(float(overheads.min()), 3),
        "reset_s_median": round(float(np.median(resets)), 3),
        "reset_s_max": round(float(np.max(resets)), 3),
        "rss_mb_before_200_resets": round(rss0, 1),
        "rss_mb_after_200_resets": round(rss1, 1),
    }
    for k, v in result.items():
        print(f"{k:38s} {v}")
    return result


if __name__ == "__main__":
    main()

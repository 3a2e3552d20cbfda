"""Env speed over a dozen fields: steps/s with three cameras (median and slowest field, with their corn's
triangle counts) against a bare step-and-render loop of each field's own model, and with the corn's level
of detail at `LOD_DISTANCE`; reset time; memory."""

from __future__ import annotations

import resource
import time

import numpy as np

from lerobot_rowturn.constants import CAMERAS
from lerobot_rowturn.sim.env import CornRowTurnEnv

STEPS = 150


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def env_steps_per_s(env: CornRowTurnEnv, seed: int) -> float:
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    actions = np.column_stack([rng.uniform(0.2, 0.6, STEPS), rng.uniform(-2, 2, STEPS)]).astype(np.float32)
    for a in actions[:5]:
        env.step(a)
    t = time.perf_counter()
    for a in actions:
        env.step(a)  # an episode that ends early keeps stepping its final state: same work per step
    return STEPS / (time.perf_counter() - t)


def bare_steps_per_s(env: CornRowTurnEnv) -> float:
    """Step the env's own compiled model and render its three cameras with `mujoco.Renderer`."""
    import mujoco  # after lerobot_rowturn, which selects headless EGL

    model, data = env.world.model, env.data
    h, w = env.image_size
    renderer = mujoco.Renderer(model, h, w)
    option = mujoco.MjvOption()
    option.geomgroup[3] = 0
    substeps = round(env.control_dt / model.opt.timestep)
    rng = np.random.default_rng(0)
    for _ in range(5):
        mujoco.mj_step(model, data, nstep=substeps)
    t = time.perf_counter()
    for _ in range(STEPS):
        data.ctrl[:] = rng.uniform(-5, 5, model.nu)
        mujoco.mj_step(model, data, nstep=substeps)
        for cam in CAMERAS:
            renderer.update_scene(data, camera=cam, scene_option=option)
            renderer.render()
    rate = STEPS / (time.perf_counter() - t)
    renderer.close()
    return rate


FIELDS = 12
"""Default-preset fields (seeds 0..11) the step rate is measured over: their corn differs several-fold."""
LOD_DISTANCE = 2.0
"""The corn level of detail measured beside full detail (`CornRowTurnEnv` ``corn_lod_distance``)."""
LARGE_IMAGE, LARGE_FIELDS = (240, 320), 3
"""The paper's camera size, measured on the first fields only."""


def corn_triangles(env: CornRowTurnEnv) -> int:
    """Triangles of the field's corn (the robot has none), at full detail."""
    return int(env.world.model.mesh_facenum.sum())


def main() -> dict[str, float]:
    env, lod = CornRowTurnEnv(), CornRowTurnEnv(corn_lod_distance=LOD_DISTANCE)
    env.reset(seed=0)
    fields = []
    for seed in range(FIELDS):  # interleaved per field, so that all three see the same load
        rate = env_steps_per_s(env, seed)
        fields.append(
            {
                "seed": seed,
                "triangles": corn_triangles(env),
                "env": rate,
                "bare": bare_steps_per_s(env),
                "lod": env_steps_per_s(lod, seed),
            }
        )
    lod.close()
    large = CornRowTurnEnv(image_height=LARGE_IMAGE[0], image_width=LARGE_IMAGE[1])
    large_rates = [env_steps_per_s(large, seed) for seed in range(LARGE_FIELDS)]
    large.close()
    env_rates = np.array([f["env"] for f in fields])
    ratios = np.array([f["env"] / f["bare"] for f in fields])
    slowest, median = fields[int(np.argmin(env_rates))], fields[int(np.argsort(env_rates)[FIELDS // 2])]
    for f in fields:
        print(
            f"  field {f['seed']:2d}: {f['triangles']:6d} corn triangles,"
            f" env {f['env']:6.1f} steps/s, bare loop {f['bare']:6.1f},"
            f" level of detail at {LOD_DISTANCE:g} m {f['lod']:6.1f}"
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
        "lod_steps_per_s": round(float(np.median([f["lod"] for f in fields])), 1),
        "lod_steps_per_s_slowest": round(float(min(f["lod"] for f in fields)), 1),
        "env_steps_per_s_first_fields": round(float(np.median(env_rates[:LARGE_FIELDS])), 1),
        "env_steps_per_s_240x320_first_fields": round(float(np.median(large_rates)), 1),
        "lod_over_full_detail": round(float(np.median([f["lod"] / f["env"] for f in fields])), 3),
        "triangles_median_field": median["triangles"],
        "triangles_slowest_field": slowest["triangles"],
        "bare_steps_per_s": round(float(np.median([f["bare"] for f in fields])), 1),
        "env_over_bare": round(float(np.median(ratios)), 3),
        "env_over_bare_min": round(float(ratios.min()), 3),
        "reset_s_median": round(float(np.median(resets)), 3),
        "reset_s_max": round(float(np.max(resets)), 3),
        "rss_mb_before_200_resets": round(rss0, 1),
        "rss_mb_after_200_resets": round(rss1, 1),
    }
    for k, v in result.items():
        print(f"{k:28s} {v}")
    return result


if __name__ == "__main__":
    main()

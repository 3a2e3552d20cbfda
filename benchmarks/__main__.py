"""Run every benchmark in one process, side by side, and print one JSON line with all figures."""

from __future__ import annotations

import importlib
import json
import platform
import sys
import time

BENCHMARKS: dict[str, list[str]] = {  # module -> its argv
    "bench_env": [],
    "bench_cameraless": [],
    "bench_mpc": ["--episodes", "4", "--collect", "10"],
    "bench_convert": [],
    "bench_import": [],
    "bench_eval": [],
    "bench_dagger": [],
    "bench_train": [],
    "bench_train_step": [],
}


def main(names: list[str]) -> dict:
    figures: dict[str, object] = {
        "machine": f"{platform.processor() or platform.machine()}, {__import__('os').cpu_count()} cores",
        "python": platform.python_version(),
    }
    for name in names or BENCHMARKS:
        print(f"== {name}", flush=True)
        start = time.perf_counter()
        module = importlib.import_module(f"benchmarks.{name}")
        figures[name] = module.main(BENCHMARKS[name])
        print(f"   ({time.perf_counter() - start:.0f} s)", flush=True)
    print(json.dumps(figures))
    return figures


if __name__ == "__main__":
    main(sys.argv[1:])

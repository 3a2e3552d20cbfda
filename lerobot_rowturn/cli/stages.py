"""The ``rowturn`` stages by name, and the building blocks of the multi-stage commands (``quickstart``,
``recipe``, ``dagger``): cached stages, in-process ``rowturn`` stages, evaluations on several tasks and
stock ``lerobot-train`` runs that resume where they stopped.

Each stage module defines ``add_arguments(parser)`` and ``run(args) -> dict``; it is imported by name
here, so that a stage that runs other stages imports none of them, and ``--help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import os
import shlex
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path
from typing import Any

from lerobot_rowturn.data.processes import end_with_parent

STAGES = {
    "collect": "lerobot_rowturn.cli.collect",
    "teleop": "lerobot_rowturn.cli.teleop",
    "import-bag": "lerobot_rowturn.cli.import_bag",
    "convert": "lerobot_rowturn.cli.convert",
    "push": "lerobot_rowturn.cli.push",
    "push-env": "lerobot_rowturn.cli.push_env",
    "eval": "lerobot_rowturn.cli.evaluate",
    "compare": "lerobot_rowturn.cli.compare",
    "attention": "lerobot_rowturn.cli.attention",
    "quickstart": "lerobot_rowturn.cli.quickstart",
    "recipe": "lerobot_rowturn.cli.recipe",
    "dagger": "lerobot_rowturn.cli.dagger",
}


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Each flag's default after its help, unless the help states it already or there is none (``None``)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if "(default" in text or action.default is None or action.default is argparse.SUPPRESS:
            return text
        return super()._get_help_string(action)


def add_stage(sub: Any, name: str) -> None:
    """Add stage ``name`` to the subparsers ``sub``, its module's docstring as its help (argparse expands
    ``%`` in a help string, so a literal one is doubled)."""
    if importlib.util.find_spec(STAGES[name]) is None:
        return
    module = importlib.import_module(STAGES[name])
    doc = (module.__doc__ or "").strip()
    p = sub.add_parser(
        name,
        help=doc.splitlines()[0].replace("%", "%%") if doc else None,
        description=doc,
        formatter_class=HelpFormatter,
    )
    module.add_arguments(p)
    p.set_defaults(_run=module.run)


def stage(out: Path, name: str, work: Callable[[], dict[str, Any]]) -> dict[str, Any]:
    """Run ``work`` unless an earlier run finished it; its summary is kept in ``stages/<name>.json``."""
    done = out / "stages" / f"{name}.json"
    if done.is_file():
        print(f"[{out.name}] {name}: done earlier, reused", file=sys.stderr, flush=True)
        return json.loads(done.read_text())
    print(f"[{out.name}] {name} ...", file=sys.stderr, flush=True)
    start = time.perf_counter()
    summary = {**work(), "stage_seconds": round(time.perf_counter() - start, 1)}
    done.parent.mkdir(parents=True, exist_ok=True)
    done.write_text(json.dumps(summary, indent=2))
    return summary


def run_rowturn(name: str, argv: list[str]) -> dict[str, Any]:
    """Run one ``rowturn`` stage in this process, exactly as the console script would; its summary gains
    the pasteable ``command``."""
    parser = argparse.ArgumentParser(prog="rowturn")
    add_stage(parser.add_subparsers(dest="stage", required=True), name)
    args = parser.parse_args([name, *argv])
    return {**args._run(args), "command": shlex.join(["rowturn", name, *argv])}


def task_grid(directions: Sequence[str], rows_to_skip: Sequence[int]) -> list[tuple[str, int]]:
    """``(direction, rows_to_skip)`` of every direction with every rows-to-skip, skip by skip."""
    return [(d, s) for s in rows_to_skip for d in directions]


def task_code(direction: str, rows_to_skip: int) -> str:
    """A task's Field Robot Event code, e.g. ``2L``: turn left, skip one row (from any start lane)."""
    from lerobot_rowturn.sim.task import Task  # here: --help loads no simulator

    return Task(0, direction, rows_to_skip).fre_code


def task_folder(folder: Path, tasks: list[tuple[str, int]], code: str) -> Path:
    """Where task ``code`` of ``tasks`` is evaluated: ``folder/<code>`` where there are several, else
    ``folder``."""
    return folder / code if len(tasks) > 1 else folder


def evaluate_tasks(
    out: Path,
    name: str,
    folder: Path,
    argv: list[str],
    tasks: list[tuple[str, int]],
    stages: dict[str, dict[str, Any]],
) -> dict[str, Any]:
    """``rowturn eval`` with ``argv`` (its ``--seed``, ``--episodes`` and ``--demos``, no task) on each
    ``(direction, rows_to_skip)`` of ``tasks``, each a stage of ``out`` (``name``, or ``name_<task>`` where
    there are several, `task_code`) into its `task_folder`; returns the metrics of all their episodes
    together, with ``by_task``. Several tasks also get their pooled ``episodes.jsonl``, ``metrics.json``,
    ``metrics.md`` and ``birdseye.png`` in ``folder``, where one task has its own."""
    from lerobot_rowturn.evaluation.metrics import markdown_table

    several = len(tasks) > 1
    seed, n = int(argv[argv.index("--seed") + 1]), int(argv[argv.index("--episodes") + 1])
    for direction, skip in tasks:
        code = task_code(direction, skip)
        where = task_folder(folder, tasks, code)
        task = ["--direction", direction, "--rows-to-skip", str(skip), "--out", str(where)]
        key = f"{name}_{code}" if several else name
        stages[key] = stage(out, key, partial(run_rowturn, "eval", [*argv, *task]))
    metrics, episodes = tasks_metrics(folder, tasks, seed, n)
    if several:  # the pooled evaluation, as `rowturn eval` writes one (`rowturn compare` reads it)
        from lerobot_rowturn.evaluation.plots import birdseye_figure, load_demonstrations, tracks_from_records
        from lerobot_rowturn.evaluation.runners import write_as_one_run

        write_as_one_run(folder, episodes)
        metrics = {"evaluated": f"{name} on {len(tasks)} tasks", "seed": seed, **metrics}
        (folder / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
        title = f"CornRowTurn-v0: {name}, {', '.join(metrics['by_task'])}"
        (folder / "metrics.md").write_text(markdown_table(metrics, title=title))
        demos = load_demonstrations(argv[argv.index("--demos") + 1]) if "--demos" in argv else []
        birdseye_figure(
            {"demonstrations": demos, "evaluation": tracks_from_records(episodes)}, folder / "birdseye.png"
        )
    return metrics


def tasks_metrics(
    folder: Path, tasks: list[tuple[str, int]], seed: int, n: int
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The metrics of every task's evaluation in ``folder`` (each in its `task_folder`, as `evaluate_tasks`
    writes them) together, with ``by_task``, and their episodes; refuses a task whose
    episodes are not those of the ``n`` seeds from ``seed``, on that task."""
    from lerobot_rowturn.evaluation.metrics import aggregate, read_jsonl, summarize
    from lerobot_rowturn.evaluation.runners import EPISODES_FILE

    episodes, by_task = [], {}
    for direction, skip in tasks:
        code = task_code(direction, skip)
        path = task_folder(folder, tasks, code) / EPISODES_FILE
        if not path.is_file():
            raise ValueError(f"{path}: no evaluation of task {code}")
        records = read_jsonl(path, start_seed=seed, n_episodes=n)
        found = [(r["seed"], r["direction"], r["rows_to_skip"]) for r in records]
        if found != [(seed + k, direction, skip) for k in range(n)]:
            raise ValueError(f"{path}: not the {n} episodes of task {code} from seed {seed}")
        episodes += records
        by_task[code] = summarize(records)
    return {**aggregate(episodes), "by_task": by_task}, episodes


def commands_as_run(stages: dict[str, dict[str, Any]]) -> list[str]:
    """A Markdown code block of every stage's pasteable command, in the order the stages ran."""
    return ["```bash", *[s["command"] for s in stages.values() if s.get("command")], "```"]


def write_report(out: Path, template: str, stages: dict[str, dict[str, Any]], **context: Any) -> Path:
    """Render ``report_templates/<template>`` (Jinja2) with ``context``, the stages' summaries by name
    and their commands (``commands``) into ``out/REPORT.md``."""
    import jinja2

    text = (Path(__file__).with_name("report_templates") / template).read_text()
    env = jinja2.Environment(undefined=jinja2.StrictUndefined, keep_trailing_newline=True)
    report = out / "REPORT.md"
    report.write_text(
        env.from_string(text).render(**stages, commands="\n".join(commands_as_run(stages)), **context)
    )
    return report


def lerobot_train_program() -> str:
    """``lerobot-train`` beside this interpreter (the venv's, even when it is not on PATH)."""
    beside = Path(sys.executable).with_name("lerobot-train")
    return str(beside) if beside.is_file() else shutil.which("lerobot-train") or "lerobot-train"


def last_checkpoint(run_dir: Path) -> Path:
    return run_dir / "checkpoints" / "last" / "pretrained_model"


def lerobot_train(run_dir: Path, flags: list[str], log: Path, *, resume: bool) -> list[str]:
    """Run stock ``lerobot-train`` with ``flags`` into ``run_dir``; returns the command as run.

    With ``resume`` and a checkpoint in ``run_dir``, training continues from it (``--resume=true``);
    otherwise a half-finished ``run_dir`` is started again.
    """
    config = last_checkpoint(run_dir) / "train_config.json"
    if resume and config.is_file():
        command = [lerobot_train_program(), f"--config_path={config}", "--resume=true"]
    else:
        shutil.rmtree(run_dir, ignore_errors=True)
        command = [lerobot_train_program(), *flags, f"--output_dir={run_dir}"]
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    # One torch thread unless told otherwise: beside the loader workers a second thread waits at every
    # operator's barrier for a descheduled core (several times slower on two cores).
    env.setdefault("OMP_NUM_THREADS", "1")
    with open(log, "a") as f:
        # Ends with this process, as a user expects: a rerun resumes it (`resume`) or starts it again.
        result = subprocess.run(
            command, env=env, stdout=f, stderr=subprocess.STDOUT, check=False, preexec_fn=end_with_parent()
        )
    if result.returncode:
        raise RuntimeError(f"lerobot-train failed (exit {result.returncode}); see {log}")
    return command

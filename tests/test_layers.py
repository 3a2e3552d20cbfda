"""The package's architecture: each subpackage imports only itself and the layers below it, no module
imports in a loop, and the dataset code never loads the simulator."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import lerobot_rowturn

PACKAGE = Path(lerobot_rowturn.__file__).parent
LAYERS = {
    # layer 0: the registration, shared constants and the asset packages
    "lerobot_rowturn": 0,
    "lerobot_rowturn.constants": 0,
    "lerobot_rowturn.lidar_grid": 0,
    "lerobot_rowturn.envs": 0,
    "lerobot_rowturn.datasets_cards": 0,
    "lerobot_rowturn.sim": 1,
    "lerobot_rowturn.experts": 2,
    "lerobot_rowturn.data": 3,
    "lerobot_rowturn.evaluation": 4,
    "lerobot_rowturn.plugin": 5,
    "lerobot_rowturn.cli": 6,
}
ROOT = Path(lerobot_rowturn.__file__).parents[1]


def _modules() -> dict[str, Path]:
    files = list(PACKAGE.rglob("*.py")) + list((ROOT / "envs").glob("*.py"))
    files += list((ROOT / "datasets_cards").glob("*.py"))
    out = {}
    for f in files:
        if f.is_relative_to(PACKAGE):
            parts = f.relative_to(PACKAGE.parent).with_suffix("").parts
        else:  # envs/ and datasets_cards/ install as lerobot_rowturn.envs and .datasets_cards
            parts = ("lerobot_rowturn", *f.relative_to(ROOT).with_suffix("").parts)
        parts = parts[:-1] if parts[-1] == "__init__" else parts
        out[".".join(parts)] = f
    return out


def _imports(path: Path, modules: dict[str, Path]) -> set[str]:
    """Our modules that ``path`` imports anywhere (module level, in functions, under TYPE_CHECKING)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        found |= {n for n in names if n in modules}
    return found


def _layer(module: str) -> tuple[str, int]:
    home = max((p for p in LAYERS if module == p or module.startswith(p + ".")), key=len)
    return home, LAYERS[home]


def test_every_module_has_a_layer():
    for module in _modules():
        assert _layer(module)[0] != "lerobot_rowturn" or module == "lerobot_rowturn", module


def test_layers_import_only_themselves_and_below():
    modules = _modules()
    wrong = []
    for module, path in modules.items():
        home, layer = _layer(module)
        for target in _imports(path, modules):
            target_home, target_layer = _layer(target)
            if target_layer > layer or (0 < layer == target_layer and target_home != home):
                wrong.append(f"{module} -> {target}")
    assert not wrong, "imports up or across the layers:\n" + "\n".join(wrong)


def test_no_import_loop():
    modules = _modules()
    graph = {m: _imports(p, modules) - {m} for m, p in modules.items()}
    # A module importing its own package's __init__ is not a loop in the sense that matters here.
    graph = {m: {t for t in ts if not m.startswith(t + ".")} for m, ts in graph.items()}
    state: dict[str, int] = {}
    loops = []

    def visit(m: str, stack: list[str]) -> None:
        state[m] = 1
        for t in graph[m]:
            if state.get(t) == 1:
                loops.append(" -> ".join([*stack[stack.index(t) :], t]))
            elif t not in state:
                visit(t, [*stack, t])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert not loops, "import loops:\n" + "\n".join(loops)


def test_dataset_code_does_not_import_the_simulator():
    code = (
        "import sys\n"
        "import lerobot_rowturn.data.convert, lerobot_rowturn.data.cards, lerobot_rowturn.data.schema\n"
        "import lerobot_rowturn.data.episodes, lerobot_rowturn.cli.convert\n"
        "print(sorted(sys.modules))"
    )
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    for heavy in ("mujoco", "cv2", "casadi", "lerobot_rowturn.sim", "lerobot_rowturn.experts"):
        assert f"'{heavy}'" not in loaded, heavy

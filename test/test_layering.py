"""Imports go one way: interface → nodes → bringup, and the simulator depends on the interface and the nodes' pure
helpers only. The controller and the learner load no simulator and no experiment layer."""
import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("dpo_ros", "sim_bridge")


@pytest.mark.parametrize("node", ["controller", "learner"])
def test_the_controller_and_the_learner_import_no_simulator_and_no_experiment_layer(node):
    check = (f"import dpo_ros.nodes.{node}, sys; loaded = set(sys.modules); "
             "assert not {'mujoco', 'sim_bridge'} & loaded, sorted({'mujoco', 'sim_bridge'} & loaded); "
             "assert not [m for m in loaded if m.startswith('dpo_ros.experiments')], "
             "sorted(m for m in loaded if m.startswith('dpo_ros.experiments'))")
    done = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr


def module_name(path: Path, root: Path) -> str:
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(path: Path, root: Path) -> set[str]:
    """Every project module ``path`` imports (relative imports resolved), at any depth of the file."""
    name, found = module_name(path, root), set()
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[:len(parts) - node.level + 1] + ([base] if base else []))
            found |= {base} | {f"{base}.{alias.name}" for alias in node.names}
    return {m for m in found if m.split(".")[0] in PACKAGES}


def unit(module: str) -> str:
    """The layer a module belongs to: sim_bridge as a whole, dpo_ros by its subpackage or top-level module."""
    parts = module.split(".")
    return "sim_bridge" if parts[0] == "sim_bridge" else ".".join(parts[:2])


def layer_graph(root: Path) -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            source = unit(module_name(path, root))
            graph.setdefault(source, set()).update(unit(m) for m in imported_modules(path, root) if unit(m) != source)
    return graph


def reaches(graph: dict, start: str, goal: str) -> bool:
    seen, todo = set(), [start]
    while todo:
        current = todo.pop()
        for nxt in graph.get(current, ()):
            if nxt == goal:
                return True
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    return False


def test_no_import_cycle_joins_dpo_ros_and_sim_bridge():
    graph = layer_graph(ROOT)
    assert "dpo_ros.nodes" in graph["sim_bridge"] and "dpo_ros.interface" in graph["dpo_ros.nodes"]
    back = sorted(layer for layer in graph["sim_bridge"] if reaches(graph, layer, "sim_bridge"))
    assert back == [], f"sim_bridge imports {back}, which import sim_bridge again"


def test_the_cycle_check_sees_a_planted_cycle(tmp_path):
    for package, files in {"dpo_ros": {"nodes/__init__.py": "", "nodes/x.py": "from ..tasks import y\n",
                                       "tasks/__init__.py": "", "tasks/y.py": "import sim_bridge.world\n"},
                           "sim_bridge": {"__init__.py": "", "world.py": "", "node.py": "from dpo_ros.nodes import x\n"}
                           }.items():
        for name, text in files.items():
            (tmp_path / package / name).parent.mkdir(parents=True, exist_ok=True)
            (tmp_path / package / name).write_text(text)
    graph = layer_graph(tmp_path)
    assert reaches(graph, "dpo_ros.nodes", "sim_bridge") and "dpo_ros.nodes" in graph["sim_bridge"]


def test_the_cartpole_learner_and_its_declared_reward_model_load_no_simulator_and_no_experiment_layer():
    # The learner's whole set-up of the cart-pole (its interface, the declared reward as DPO's reward model, the
    # agent) and the controller's interface read: none of it may need the world that computes the same reward.
    check = ("import sys, numpy as np; import dpo_ros.nodes.controller, dpo_ros.nodes.learner; "
             "from dpo_ros.config_files import config_interface_path; from dpo_ros.interface import load_interface; "
             "from dpo_ros.learning.agent import DPOAgent; from dpo_ros.learning.config import resolve_config; "
             "from dpo_ros.learning.robot_task import interface_setup; "
             "config = resolve_config('cartpole-adaptation', 'dpo'); "
             "robot = load_interface(config_interface_path(config)); setup = interface_setup(config, robot); "
             "DPOAgent(config, setup); "
             "assert setup.task_model.reward_fn(None, None, np.array([[1.5, 9.0, 0.1, 9.0]]))[0] == -0.5; "
             "loaded = set(sys.modules); "
             "assert not {'mujoco', 'sim_bridge'} & loaded, sorted({'mujoco', 'sim_bridge'} & loaded); "
             "assert not [m for m in loaded if m.startswith('dpo_ros.experiments')], "
             "sorted(m for m in loaded if m.startswith('dpo_ros.experiments'))")
    done = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr

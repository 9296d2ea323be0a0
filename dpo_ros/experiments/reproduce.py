"""``python -m dpo_ros.experiments reproduce``: every experiment behind docs/results.md, then its tables and figures.

The parts, in order: Minigolf (§6.1), the Double Integrator grid study and its evaluation (§6.2), the
robot's fault suite and the thesis settings (§6.3), the cart-pole's motor fault, and the ROS demo (``bringup``). Each run goes to its
own directory under OUT (``OUT/minigolf/dpo``, ``OUT/robot/suite``, ``OUT/demo`` …) with the seed-level
resume of the runner, so a stopped reproduction continues where it stopped; a part finished at the same
scale is skipped. ``OUT/reproduce.json`` records each part's scale, wall time, commit and date; the
tables (``OUT/tables/*.md``) and figures (``OUT/figures/*.png``) are rendered from the summary.json files
by ``render.py``.

``--scale full`` is the settings of docs/results.md; ``--scale smoke`` the same runs with 2 seeds,
3 iterations and tiny batches (every table and figure, in about a minute: the test of this command).
"""
from __future__ import annotations

import json
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from .config import resolve_with_options
from .provenance import stamp
from .runner import run_experiment, write_json_atomic


@dataclass(frozen=True)
class Scale:
    seeds: dict[str, int]               # seeds per task
    iterations: dict[str, int | None]   # None: the task config's value
    sets: dict[str, list[str]] = field(default_factory=dict)  # extra --set values per task
    test_episodes: int | None = None    # Double Integrator final-policy episodes (None: the reference's 400 k)


# the guard's first candidate after one batch: 3 iterations still update and calibrate
ROBOT_SMOKE = ["batch.episodes=2", "batch.steps=40", "reference.episodes=2", "guard.min_evidence=1"]
SCALES = {
    "full": Scale(seeds={"minigolf": 10, "double-integrator": 5, "robot-adaptation": 10, "cartpole-adaptation": 10},
                  iterations={"minigolf": None, "double-integrator": None, "robot-adaptation": None,
                              "cartpole-adaptation": None}),
    "smoke": Scale(seeds={"minigolf": 2, "double-integrator": 2, "robot-adaptation": 2, "cartpole-adaptation": 2},
                   iterations={"minigolf": 3, "double-integrator": 3, "robot-adaptation": 3, "cartpole-adaptation": 3},
                   sets={"minigolf": ["batch.episodes=40"], "double-integrator": ["batch.episodes=20"],
                         "robot-adaptation": ROBOT_SMOKE, "cartpole-adaptation": ROBOT_SMOKE},
                   test_episodes=2000),
}

# (directory under OUT/minigolf, --algo, extra --set): the rows of the Minigolf table
MINIGOLF_RUNS = [("dpo", "dpo", []), ("dpo-interval", "dpo-interval", []), ("dpo-nearest", "dpo-nearest", []),
                 ("dpo-interval-nearest", "dpo-interval", ["dpo.projection_targets=nearest"]),
                 ("reinforce", "reinforce", []), ("reinforce-star", "reinforce-star", [])]
DI_GRIDS = [3, 5, 9, 13]
SUITE = {"algos": ["dpo", "pgpe"], "modes": ["episodic", "continuous"], "offsets": [-35, -20, 0, 20, 35]}
MIDRUN = {"algos": ["dpo"], "modes": ["continuous"], "offsets": [20, -35], "sets": ["env.fault_at_iteration=20"]}
CARTPOLE = {"algos": ["dpo"], "modes": ["episodic", "continuous"], "offsets": [0.6], "task": "cartpole-adaptation"}


class Reproduction:
    """One reproduction directory: its scale, the cluster its seeds run on, and the record of its parts."""

    def __init__(self, out: Path, scale: str, cluster=None, workers=None):
        self.out, self.scale_name, self.scale, self.cluster, self.workers = out, scale, SCALES[scale], cluster, workers
        self.manifest_path = out / "reproduce.json"
        self.manifest = json.loads(self.manifest_path.read_text()) if self.manifest_path.is_file() else \
            {"scale": scale, "parts": {}}
        if self.manifest["scale"] != scale:
            raise ValueError(f"{out} holds a --scale {self.manifest['scale']} reproduction; "
                             f"choose another --out for --scale {scale}")

    def config(self, task: str, algo: str, sets=()) -> dict:
        return resolve_with_options(task, algo, [*self.scale.sets.get(task, []), *sets],
                                    {"iterations": ("--iterations", self.scale.iterations[task])})

    def seeds(self, task: str) -> list[int]:
        return list(range(self.scale.seeds[task]))

    def run(self, out: Path, task: str, algo: str, sets=(), seeds=None) -> dict:
        return run_experiment(self.config(task, algo, sets), seeds or self.seeds(task), out, workers=self.workers,
                              resume=True, cluster=self.cluster)

    def part(self, name: str, body: Callable[[], None]) -> None:
        """Run one part unless it is finished; its wall time adds up over interrupted invocations."""
        entry = self.manifest["parts"].get(name, {})
        if entry.get("done"):
            print(f"== {name}: finished earlier ({entry['seconds']:.0f} s at {entry['commit']}, {entry['date']}); "
                  "skipped", flush=True)
            return
        print(f"== {name}", flush=True)
        start = time.perf_counter()
        body()
        seconds = entry.get("seconds", 0.0) + time.perf_counter() - start
        self.manifest["parts"][name] = {"done": True, "seconds": seconds, **stamp()}
        write_json_atomic(self.manifest_path, self.manifest)
        print(f"== {name}: {seconds:.0f} s", flush=True)

    # -- the parts -----------------------------------------------------------------------------------------

    def minigolf(self) -> None:
        for name, algo, sets in MINIGOLF_RUNS:
            self.run(self.out / "minigolf" / name, "minigolf", algo, sets)

    def double_integrator(self) -> None:
        from .references import TEST_EPISODES, final_policy_returns
        from .plots import load_summaries

        root = self.out / "double-integrator"
        self.run(root / "pgpe", "double-integrator", "pgpe")
        for bins in DI_GRIDS:
            self.run(root / f"dpo-{bins}x{bins}", "double-integrator", "dpo", [f"grid.bins=[{bins},{bins}]"])
        self.run(root / "nearest-9x9", "double-integrator", "dpo-nearest", seeds=[0])
        episodes = self.scale.test_episodes or TEST_EPISODES
        evaluation = {}
        for d in sorted(p for p in root.iterdir() if (p / "summary.json").is_file()):
            returns = final_policy_returns(load_summaries([d])[0], episodes)
            evaluation[d.name] = {"episodes": episodes, "final_policy_per_seed": returns.tolist()}
            print(f"{d.name}: final policy {returns.mean():.4f} over {len(returns)} seed(s), {episodes} episodes",
                  flush=True)
        write_json_atomic(root / "evaluation.json", evaluation)

    def _suite(self, out: Path, spec: dict) -> None:
        from .faults import run_suite

        task = spec.get("task", "robot-adaptation")
        run_suite(spec["algos"], spec["modes"], spec["offsets"], self.seeds(task), out,
                  [*self.scale.sets.get(task, []), *spec.get("sets", [])], self.scale.iterations[task], self.workers,
                  self.cluster, task)

    def fault_suite(self) -> None:
        self._suite(self.out / "robot" / "suite", SUITE)
        self._suite(self.out / "robot" / "suite-midrun", MIDRUN)

    def cartpole(self) -> None:
        """The cart-pole's motor fault, both batch modes (docs/architecture.md, cart-pole)."""
        self._suite(self.out / "cartpole" / "suite", CARTPOLE)

    def robot_thesis(self) -> None:
        root = self.out / "robot" / "thesis"
        self.run(root / "dpo-thesis-20", "robot-adaptation", "dpo-thesis")
        self.run(root / "dpo-thesis--35", "robot-adaptation", "dpo-thesis", ["env.compass_offset_deg=-35"])

    def demo(self) -> None:
        """The ROS demo as ``make demo`` runs it (its own processes; resumed by bringup itself)."""
        command = [sys.executable, "-m", "dpo_ros.bringup", "robot-adaptation", "--out", str(self.out / "demo")]
        iterations = self.scale.iterations["robot-adaptation"]
        command += [] if iterations is None else ["--iterations", str(iterations)]
        for text in self.scale.sets.get("robot-adaptation", []):
            command += ["--set", text]
        done = subprocess.run(command)
        if done.returncode != 0:
            raise RuntimeError(f"the ROS demo failed (exit {done.returncode}): {' '.join(command)}")


PARTS = {"minigolf": Reproduction.minigolf, "double-integrator": Reproduction.double_integrator,
         "fault-suite": Reproduction.fault_suite, "robot-thesis": Reproduction.robot_thesis,
         "cartpole": Reproduction.cartpole, "demo": Reproduction.demo}


def reproduce(out: Path, scale: str, parts=None, cluster=None, workers=None) -> dict:
    """Run (or resume) the chosen parts (default: all), then render every table and figure that has its runs."""
    from .render import render_all

    out.mkdir(parents=True, exist_ok=True)
    unknown = sorted(set(parts or []) - set(PARTS))
    if unknown:
        raise ValueError(f"unknown part(s) {', '.join(unknown)}; choose from {', '.join(PARTS)}")
    work = Reproduction(out, scale, cluster, workers)
    for name, body in PARTS.items():
        if parts is None or name in parts:
            work.part(name, lambda: body(work))
    rendered = render_all(out)
    for path in rendered:
        print(f"rendered {path}", flush=True)
    return work.manifest

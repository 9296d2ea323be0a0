"""``python -m dpo_ros.experiments show RUN_DIR``: see what the robot does under the factory, faulty and learnt θ."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

from .replay import load_show_run, record
from .trajectories import plot_trajectories

SHOWN_EPISODES = 3


def show_run(run_dir: Path, seed: Optional[int] = None, iteration: Optional[int] = None,
             episodes: int = SHOWN_EPISODES, video: bool = False, output: Optional[Path] = None) -> list[Path]:
    """Write the figure (``output``, default RUN_DIR/trajectories.png) and, with ``video``, the film
    RUN_DIR/robot.mp4 (robot.gif without an encoder); returns the paths written."""
    if episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {episodes}")
    run_dir = Path(run_dir)
    shown = load_show_run(run_dir, seed, iteration)
    env, steps = shown.config["env"], shown.config["batch"]["steps"]
    traces = [record(policy, env, shown.seed, episodes, steps) for policy in shown.policies]
    title = (f"{run_dir.name} ({shown.config['algo']}, {shown.config['batch']['mode']} batches): seed {shown.seed}, "
             f"{steps}-step episodes of World({shown.seed}); θ after {shown.iteration} of {shown.iterations} iterations")
    written = [plot_trajectories(shown.policies, traces, env["goal_radius"], env["placement_extent"],
                                 Path(output) if output else run_dir / "trajectories.png", title)]
    if video:
        from .video import write_video

        written.append(write_video(shown.policies, env, shown.seed, episodes, steps, run_dir / "robot.mp4"))
    return written

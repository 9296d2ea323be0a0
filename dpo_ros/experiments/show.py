"""``python -m dpo_ros.experiments show RUN_DIR``: see what the robot does under the factory, faulty and learnt θ."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

from .replay import load_show_run, record
from .trajectories import plot_trajectories

SHOWN_EPISODES = 3


def show_run(run_dir: Path, seed: Optional[int] = None, iteration: Optional[int] = None,
             episodes: int = SHOWN_EPISODES, video: bool = False) -> list[Path]:
    """Write RUN_DIR/trajectories.png and, with ``video``, the film (robot.mp4, or robot.gif without an encoder)."""
    if episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {episodes}")
    run_dir = Path(run_dir)
    shown = load_show_run(run_dir, seed, iteration)
    env, steps = shown.config["env"], shown.config["batch"]["steps"]
    traces = [record(policy, env, shown.seed, episodes, steps) for policy in shown.policies]
    title = (f"{run_dir.name}: seed {shown.seed}, {steps}-step episodes of World({shown.seed}); "
             f"θ after {shown.iteration} of {shown.iterations} iterations")
    written = [plot_trajectories(shown.policies, traces, env["goal_radius"], env["placement_extent"],
                                 run_dir / "trajectories.png", title)]
    if video:
        from .video import write_video

        written.append(write_video(shown.policies, env, shown.seed, episodes, steps, run_dir / "robot.mp4"))
    return written

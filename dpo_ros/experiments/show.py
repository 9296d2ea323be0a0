"""``python -m dpo_ros.experiments show RUN_DIR``: see what the robot does under the factory, faulty and learnt θ."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

from .replay import ShowRun, load_show_run, record, record_observations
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
    if shown.config["task"] == "cartpole-adaptation":
        if video:
            raise ValueError("--video films the point robot; the cart-pole has its figure only")
        return [show_cartpole(run_dir, shown, episodes, output)]
    traces = [record(policy, env, shown.seed, episodes, steps) for policy in shown.policies]
    title = (f"{run_dir.name} ({shown.config['algo']}, {shown.config['batch']['mode']} batches): seed {shown.seed}, "
             f"{steps}-step episodes of World({shown.seed}); θ after {shown.iteration} of {shown.iterations} iterations")
    written = [plot_trajectories(shown.policies, traces, env["goal_radius"], env["placement_extent"],
                                 Path(output) if output else run_dir / "trajectories.png", title)]
    if video:
        from .video import write_video

        written.append(write_video(shown.policies, env, shown.seed, episodes, steps, run_dir / "robot.mp4"))
    return written


def show_cartpole(run_dir: Path, shown: ShowRun, episodes: int, output: Optional[Path]) -> Path:
    """cartpole_trajectories.png of the three policies (``output`` overrides the path)."""
    from sim_bridge.cartpole_world import CartPoleConfig, balance_reward

    from .cartpole_trajectories import plot_cartpole_trajectories

    env, steps, task = shown.config["env"], shown.config["batch"]["steps"], shown.config["task"]
    world = CartPoleConfig.from_dict({k: v for k, v in env.items() if k != "fault_at_iteration"})
    observations = [record_observations(p, env, shown.seed, episodes, steps, task) for p in shown.policies]
    # The return of the drawn steps (a caught pole's step is drawn at its new start, so this is a little kinder).
    returns = [float(balance_reward(o[:, 1:].reshape(-1, o.shape[2]), world.position_scale,
                                    world.angle_scale).sum() / episodes) for o in observations]
    title = (f"{run_dir.name} ({shown.config['algo']}, {shown.config['batch']['mode']} batches): seed {shown.seed}, "
             f"{steps}-step episodes of CartPoleWorld({shown.seed}); θ after {shown.iteration} of {shown.iterations} "
             "iterations")
    return plot_cartpole_trajectories(shown.policies, observations, world.control_period_ns / 1e9, world.fall_angle,
                                      returns, Path(output) if output else run_dir / "cartpole_trajectories.png", title)

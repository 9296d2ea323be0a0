"""``python -m dpo_ros.bench [update|world|ros|latency|learner|guard]``: runnable benchmarks, ratios against same-run baselines.

Without a sub-command every benchmark runs.
"""
from __future__ import annotations

import argparse
import sys


def _update(args) -> None:
    from . import update_timing

    update_timing.run(args.task, args.repeats, args.warmup, args.set)


def _world(args) -> None:
    from .world_speed import measure_world_speed

    r = measure_world_speed(args.steps)
    print(f"world: World.step {r['world_steps_per_s']:,.0f} control steps/s vs bare mj_step "
          f"{r['bare_steps_per_s']:,.0f}/s on the same model (×{r['frame_skip']} physics steps): "
          f"World/bare time ratio {r['overhead_ratio']:.2f}, {r['overhead_us_per_step']:.1f} µs extra per step")


def _ros(args) -> None:
    from . import ros_system

    ros_system.run(args.domain_id)


def _latency(args) -> None:
    from . import ros_system

    r = ros_system.realtime_latency(args.domain_id, args.steps, factor=args.realtime_factor)
    print(f"latency: realtime sensor→command median {r['median_ms']:.2f} ms, p99 {r['p99_ms']:.2f} ms, max "
          f"{r['max_ms']:.2f} ms over {r['samples']} steps ({r['unanswered']} unanswered), the learner updating "
          f"{r['updates']} times meanwhile (median update {r['update_median_s']:.2f} s)", flush=True)


def _learner(args) -> None:
    from . import learner_speed

    learner_speed.run(args.domain_id, args.iterations, tuple(args.set))


def _guard(args) -> None:
    from . import guard_rates

    guard_rates.run(range(args.first_seed, args.first_seed + args.seeds), args.iterations)


BENCHES = {"update": _update, "world": _world, "ros": _ros, "learner": _learner, "guard": _guard}
ALSO = {"latency": _latency}  # part of ros, on its own


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m dpo_ros.bench", description=__doc__)
    sub = parser.add_subparsers(dest="what")
    update = sub.add_parser("update", help="DPO.update phases on recorded batches")
    update.add_argument("--task", default="minigolf")
    update.add_argument("--repeats", type=int, default=7)
    update.add_argument("--warmup", type=int, default=20, help="DPO updates before the second recorded batch")
    update.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="config override, as for the experiment runner (e.g. --set 'grid.bins=[3,3]')")
    world = sub.add_parser("world", help="World.step against bare mujoco.mj_step")
    world.add_argument("--steps", type=int, default=20_000)
    ros = sub.add_parser("ros", help="lockstep steps/s vs a bare ping-pong, realtime latency")
    ros.add_argument("--domain-id", type=int, default=90)
    latency = sub.add_parser("latency", help="realtime sensor→command latency with the learner updating")
    latency.add_argument("--steps", type=int, default=10_000)
    latency.add_argument("--realtime-factor", type=float, default=1.0)
    latency.add_argument("--domain-id", type=int, default=70)
    learner = sub.add_parser("learner", help="the ROS learner's update time vs the same updates offline")
    learner.add_argument("--iterations", type=int, default=10)
    learner.add_argument("--domain-id", type=int, default=72)
    learner.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    guard = sub.add_parser("guard", help="the incumbent guard: toy rates with the real Guard, false alarms and detection on robot batches")
    guard.add_argument("--seeds", type=int, default=4)
    guard.add_argument("--first-seed", type=int, default=100)
    guard.add_argument("--iterations", type=int, default=100)
    args = parser.parse_args(argv)
    if args.what is not None:
        {**BENCHES, **ALSO}[args.what](args)
        return 0
    for name, bench in BENCHES.items():
        bench(parser.parse_args([name]))
    return 0


if __name__ == "__main__":
    sys.exit(main())

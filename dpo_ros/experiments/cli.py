"""Command line: ``python -m dpo_ros.experiments run|sweep|faults|plot|table|evaluate|factory|show|reproduce``
(also ``dpo-experiment``)."""
from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path

from .config import ConfigError, resolve_config, resolve_with_options
from .plots import plot_learning_figure, plot_visitation
from .references import TEST_EPISODES
from .runner import run_experiment
from .show import SHOWN_EPISODES, show_run


def cluster_session(args):
    """The Ray session ``--cluster ray`` asks for (shut down when the command ends), or none: local processes."""
    if args.cluster == "local":
        if args.ray_address is not None or args.ray_cpus is not None:
            raise ValueError("--ray-address and --ray-cpus need --cluster ray")
        return contextlib.nullcontext(None)
    from .cluster import RayCluster

    return RayCluster(args.ray_address, args.ray_cpus)


def _run(args) -> int:
    config = resolve_with_options(args.task, args.algo, args.set or [], {"iterations": ("--iterations", args.iterations)})
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    with cluster_session(args) as cluster:
        run_experiment(config, seeds, Path(args.out), workers=args.workers, log_every=args.log_every,
                       resume=args.resume, cluster=cluster)
    return 0


def _plot(args) -> int:
    out = Path(args.output) if args.output else Path(args.dirs[0]) / "figure.png"
    references = {}
    for text in args.reference or []:
        name, _, value = text.rpartition("=")
        if not name:
            raise ValueError(f"--reference takes NAME=VALUE, got {text!r}")
        references[name] = (float(value), "-.", "0.4")
    print(plot_learning_figure([Path(d) for d in args.dirs], out, references=references))
    if args.visitation:
        print(plot_visitation(Path(args.dirs[0]), out.with_name(out.stem + "_visitation.png")))
    return 0


def _parse_grid(text: str) -> list[int]:
    try:
        bins = [int(b) for b in text.lower().split("x")]
    except ValueError:
        raise ConfigError(f"a grid is bins per dimension joined by 'x', like 9x9; got {text!r}") from None
    if any(b < 1 for b in bins):
        raise ConfigError(f"grid bins must be >= 1, got {text!r}")
    return bins


def _sweep(args) -> int:
    """The grid-resolution study of §6.2: one run directory per grid, then one figure."""
    root = Path(args.out)
    dirs = []
    grids = [_parse_grid(text) for text in args.grids]
    with cluster_session(args) as cluster:
        for bins in grids:
            config = resolve_with_options(args.task, args.algo, (args.set or []) + [f"grid.bins={bins}"],
                                          {"iterations": ("--iterations", args.iterations)})
            out = root / f"{args.algo}-{'x'.join(map(str, bins))}"
            run_experiment(config, list(range(args.seeds)), out, workers=args.workers, log_every=args.log_every,
                           resume=args.resume, cluster=cluster)
            dirs.append(out)
    print(plot_learning_figure(dirs, root / "grid_study.png"))
    return 0


def _table(args) -> int:
    """A markdown row per run directory: what docs/results.md quotes."""
    from .plots import label_of, load_summaries

    print("| run | seeds × iterations | mean return over iterations | final return (last 10) | worst batch |"
          " failures per batch | random actions | recovery |")
    print("|---|---|---|---|---|---|---|---|")
    for d, s in zip(args.dirs, load_summaries([Path(d) for d in args.dirs])):
        m = s["summary"]

        def cell(key: str, spec: str) -> str:  # older summaries lack some keys; recovery may be undefined
            return "–" if m.get(key) is None else format(m[key], spec)

        print(f"| {label_of(s)} | {len(s['seeds'])} × {s['iterations']} | {cell('return_mean_over_iterations', '.3f')} |"
              f" {cell('return_final', '.3f')} | {cell('return_worst_batch', '.3f')} |"
              f" {cell('failures_per_batch_mean', '.2f')} | {cell('random_actions', 'd')} | {cell('recovery', '.2f')} |")
    return 0


def _evaluate(args) -> int:
    from .plots import label_of, load_summaries
    from .references import final_policy_returns, task_references

    for s in load_summaries([Path(d) for d in args.dirs]):
        returns = final_policy_returns(s, args.episodes)
        best = task_references(s["config"])["best linear policy"][0]  # recomputed for a non-default task
        print(f"{label_of(s)}: final policy {returns.mean():.4f} over {len(returns)} seeds "
              f"({100 * (returns.mean() - best) / abs(best):+.1f} % against the best linear {best}); "
              f"per seed {', '.join(f'{r:.4f}' for r in returns)}")
    return 0


def _factory(args) -> int:
    from ..config_files import config_dir
    from .factory import train_factory_policy, write_factory_policy
    from .setups import FACTORY_POLICY_FILE, simulated_robot

    if args.task == "cartpole-adaptation":
        return _cartpole_factory(args, Path(args.out) if args.out else config_dir() / simulated_robot(args.task).factory_file)
    out = Path(args.out) if args.out else config_dir() / FACTORY_POLICY_FILE
    result = train_factory_policy(args.seed, args.set or [], args.iterations)
    command = " ".join(["python -m dpo_ros.experiments factory", f"--seed {args.seed}"]
                       + ([f"--iterations {args.iterations}"] if args.iterations else [])
                       + [f"--set {a}" for a in args.set or []])
    write_factory_policy(result, out, command)
    print(f"factory policy: return {result['return']:.3f} vs goal-seeking {result['goal_seeking_return']:.3f} "
          f"({result['evaluation']}) -> {out}")
    return 0


DEFAULT_FAULTS = {"robot-adaptation": [-35, -20, 0, 20, 35], "cartpole-adaptation": [0.6]}


def _cartpole_factory(args, out: Path) -> int:
    """The cart-pole's factory θ is derived (LQR), not trained: no seed, no iterations."""
    from .cartpole_factory import cartpole_factory_policy, write_cartpole_factory_policy

    result = cartpole_factory_policy(args.set or [])
    command = " ".join(["python -m dpo_ros.experiments factory --task cartpole-adaptation"]
                       + [f"--set {a}" for a in args.set or []])
    write_cartpole_factory_policy(result, out, command)
    print(f"factory policy: θ {result['theta']}, return {result['return']:.3f} healthy and "
          f"{result['faulty_return']:.3f} faulty ({result['evaluation']}) -> {out}")
    return 0


def _faults(args) -> int:
    from .faults import run_suite

    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    with cluster_session(args) as cluster:
        run_suite(args.algos, args.modes, args.offsets or DEFAULT_FAULTS[args.task], seeds, Path(args.out),
                  args.set or [], args.iterations, args.workers, cluster, args.task)
    return 0


def _reproduce(args) -> int:
    from .render import update_docs
    from .reproduce import reproduce

    with cluster_session(args) as cluster:
        reproduce(Path(args.out), args.scale, args.parts, cluster, args.workers)
    if args.update_docs:
        replaced = update_docs(Path(args.out), Path(args.update_docs), args.parts)
        print(f"{args.update_docs}: rewrote the blocks {', '.join(replaced) or '(none)'}")
    return 0


def _show(args) -> int:
    for path in show_run(Path(args.run_dir), args.seed, args.iteration, args.episodes, args.video, args.output):
        print(path)
    return 0


def add_cluster_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--cluster", choices=["local", "ray"], default="local",
                        help="where seeds run: local processes (default) or Ray tasks (pip install '.[cluster]')")
    parser.add_argument("--ray-address", default=None, metavar="ADDR",
                        help="join the Ray cluster at ADDR (HOST:PORT of `ray start --head`, or auto); "
                             "default: start a local Ray for this command")
    parser.add_argument("--ray-cpus", type=int, default=None,
                        help="CPUs of the local Ray (default: this machine's)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="dpo-experiment", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run TASK with ALGO over seeds 0..N-1")
    run.add_argument("task")
    run.add_argument("--algo", required=True)
    run.add_argument("--seeds", type=int, default=1, help="number of seeds (default 1)")
    run.add_argument("--first-seed", type=int, default=0,
                     help="seeds are first-seed … first-seed+N−1 (tuning uses seeds apart from the reported 0…N−1)")
    run.add_argument("--iterations", type=int, default=None, help="default: the task config's value")
    run.add_argument("--out", required=True)
    run.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", help="override any config value")
    run.add_argument("--workers", type=int, default=None, help="parallel seed processes (default: CPU count)")
    run.add_argument("--log-every", type=int, default=None, help="print every N iterations per seed")
    run.add_argument("--resume", action="store_true",
                     help="load the seeds an earlier run into --out finished (OUT/seeds/) instead of running them")
    add_cluster_options(run)
    run.set_defaults(func=_run)
    plot = sub.add_parser("plot", help="learning curves of one or more run directories")
    plot.add_argument("dirs", nargs="+")
    plot.add_argument("--output", "-o", default=None)
    plot.add_argument("--reference", action="append", metavar="NAME=VALUE",
                      help="a horizontal reference line on the return panel (e.g. an optimal return)")
    plot.add_argument("--visitation", action="store_true",
                      help="also the visited-cell heat map of the first directory (Figures 6.4–6.7)")
    plot.set_defaults(func=_plot)
    table = sub.add_parser("table", help="markdown summary table of run directories")
    table.add_argument("dirs", nargs="+")
    table.set_defaults(func=_table)
    evaluate = sub.add_parser("evaluate", help="Double Integrator: each seed's final θ on the best linear "
                                               "policy's test episodes (common random numbers)")
    evaluate.add_argument("dirs", nargs="+")
    evaluate.add_argument("--episodes", type=int, default=TEST_EPISODES)
    evaluate.set_defaults(func=_evaluate)
    factory = sub.add_parser("factory", help="the pre-fault policy: the point robot's trained with PGPE (no fault), "
                                             "the cart-pole's derived by LQR")
    factory.add_argument("--task", choices=["robot-adaptation", "cartpole-adaptation"], default="robot-adaptation")
    factory.add_argument("--seed", type=int, default=0)
    factory.add_argument("--iterations", type=int, default=None, help="default: factory.iterations of the config")
    factory.add_argument("--out", default=None, help="default: config/robot_factory_policy.yaml "
                                                     "(config/cartpole_factory_policy.yaml for the cart-pole)")
    factory.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE")
    factory.set_defaults(func=_factory)
    sweep = sub.add_parser("sweep", help="run TASK with ALGO on several grids (the §6.2 resolution study)")
    sweep.add_argument("task")
    sweep.add_argument("--algo", default="dpo")
    sweep.add_argument("--grids", nargs="+", default=["3x3", "5x5", "9x9", "13x13"], metavar="AxB")
    sweep.add_argument("--seeds", type=int, default=5)
    sweep.add_argument("--iterations", type=int, default=None, help="default: the task config's value")
    sweep.add_argument("--out", required=True, help="one sub-directory per grid, plus grid_study.png")
    sweep.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", help="override any config value")
    sweep.add_argument("--workers", type=int, default=None, help="parallel seed processes (default: CPU count)")
    sweep.add_argument("--log-every", type=int, default=None, help="print every N iterations per seed")
    sweep.add_argument("--resume", action="store_true", help="keep the seeds each grid's run already finished")
    add_cluster_options(sweep)
    sweep.set_defaults(func=_sweep)
    faults = sub.add_parser("faults", help="a simulated robot over fault sizes (the point robot's compass offsets, "
                                           "the cart-pole's motor efficiencies), batch modes and algorithms")
    faults.add_argument("--task", choices=list(DEFAULT_FAULTS), default="robot-adaptation")
    faults.add_argument("--algos", nargs="+", default=["dpo", "pgpe"])
    faults.add_argument("--offsets", "--faults", dest="offsets", nargs="+", type=float, default=None,
                        metavar="SIZE", help="the task's fault parameter: compass offsets in degrees (default "
                                             "-35 -20 0 20 35), motor efficiencies (default 0.6)")
    faults.add_argument("--modes", nargs="+", choices=["episodic", "continuous"], default=["episodic", "continuous"])
    faults.add_argument("--seeds", type=int, default=10)
    faults.add_argument("--first-seed", type=int, default=0)
    faults.add_argument("--iterations", type=int, default=None, help="default: the task config's value")
    faults.add_argument("--out", required=True, help="runs/<algo>-<mode>-<offset>/, faults.json, faults.md, faults.png")
    faults.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", help="override any config value")
    faults.add_argument("--workers", type=int, default=None, help="parallel seed processes (default: CPU count)")
    add_cluster_options(faults)
    faults.set_defaults(func=_faults)
    from .reproduce import PARTS

    reproduce = sub.add_parser("reproduce", help="every experiment behind docs/results.md, then its tables and "
                                                 "figures (OUT/tables, OUT/figures); resumable")
    reproduce.add_argument("--scale", choices=["smoke", "full"], default="full",
                           help="full: the settings of docs/results.md; smoke: 2 seeds, 3 iterations, tiny batches")
    reproduce.add_argument("--out", required=True)
    reproduce.add_argument("--parts", nargs="+", choices=list(PARTS), default=None, help="default: all")
    reproduce.add_argument("--workers", type=int, default=None, help="parallel seed processes (default: CPU count)")
    reproduce.add_argument("--update-docs", default=None, metavar="MARKDOWN",
                           help="rewrite the <!-- reproduce:… --> blocks of MARKDOWN (docs/results.md) from the "
                                "finished parts and copy their figures beside it (--scale full only)")
    add_cluster_options(reproduce)
    reproduce.set_defaults(func=_reproduce)
    show = sub.add_parser("show", help="robot runs: trajectories.png (and robot.mp4) of the factory θ without and "
                                       "with the fault and of a learnt θ with it")
    show.add_argument("run_dir", help="an offline robot-adaptation or cartpole-adaptation run directory, or a "
                                      "bringup run directory")
    show.add_argument("--seed", type=int, default=None, help="default: the run's first seed")
    show.add_argument("--iteration", type=int, default=None,
                      help="show the θ after this many DPO updates (0: the factory θ; default: the last)")
    show.add_argument("--episodes", type=int, default=SHOWN_EPISODES, help="episodes per policy")
    show.add_argument("--output", "-o", default=None, help="the figure's path (default: RUN_DIR/trajectories.png)")
    show.add_argument("--video", action="store_true",
                      help="also film the three policies side by side (robot.mp4, MuJoCo offscreen rendering)")
    show.set_defaults(func=_show)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ConfigError, ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

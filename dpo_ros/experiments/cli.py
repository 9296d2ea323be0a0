"""Command line: ``python -m dpo_ros.experiments run|sweep|plot|demo`` (also ``dpo-experiment``)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .config import ConfigError, resolve_config
from .plots import load_summaries, plot_learning_figure
from .references import task_references
from .runner import run_experiment


def _run(args) -> int:
    config = resolve_config(args.task, args.algo, args.set or [])
    if args.iterations is not None:
        config["iterations"] = args.iterations
    run_experiment(config, list(range(args.seeds)), Path(args.out), workers=args.workers, log_every=args.log_every)
    return 0


def _plot(args) -> int:
    out = Path(args.output) if args.output else Path(args.dirs[0]) / "figure.png"
    print(_figure([Path(d) for d in args.dirs], out))
    return 0


def _figure(dirs: list[Path], out: Path) -> Path:
    """Learning curves with the task's reference lines (e.g. the best linear policy)."""
    return plot_learning_figure(dirs, out, references=task_references(load_summaries(dirs[:1])[0]["config"]))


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
    for text in args.grids:
        bins = _parse_grid(text)
        config = resolve_config(args.task, args.algo, (args.set or []) + [f"grid.bins={bins}"])
        if args.iterations is not None:
            config["iterations"] = args.iterations
        out = root / f"{args.algo}-{'x'.join(map(str, bins))}"
        if args.resume and (out / "summary.json").is_file():
            print(f"{out}: summary.json exists, kept (--resume)")
        else:
            run_experiment(config, list(range(args.seeds)), out, workers=args.workers, log_every=args.log_every)
        dirs.append(out)
    print(_figure(dirs, root / "grid_study.png"))
    return 0


def _demo(args) -> int:
    """Minigolf side by side: DPO against REINFORCE (short, so a fresh machine sees a result quickly)."""
    root = Path(args.out)
    dirs = []
    for algo in ("dpo", "reinforce"):
        config = resolve_config("minigolf", algo, [])
        config["iterations"] = args.iterations
        run_experiment(config, list(range(args.seeds)), root / algo)
        dirs.append(root / algo)
    figure = plot_learning_figure(dirs, root / "minigolf.png")
    print(f"results: {root}/*/summary.json, figure: {figure}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="dpo-experiment", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run TASK with ALGO over seeds 0..N-1")
    run.add_argument("task")
    run.add_argument("--algo", required=True)
    run.add_argument("--seeds", type=int, default=1)
    run.add_argument("--iterations", type=int, default=None, help="default: the task config's value")
    run.add_argument("--out", required=True)
    run.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", help="override any config value")
    run.add_argument("--workers", type=int, default=None, help="parallel seed processes (default: CPU count)")
    run.add_argument("--log-every", type=int, default=None, help="print every N iterations per seed")
    run.set_defaults(func=_run)
    plot = sub.add_parser("plot", help="learning curves of one or more run directories")
    plot.add_argument("dirs", nargs="+")
    plot.add_argument("--output", "-o", default=None)
    plot.set_defaults(func=_plot)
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
    sweep.add_argument("--resume", action="store_true", help="keep grids whose summary.json already exists")
    sweep.set_defaults(func=_sweep)
    demo = sub.add_parser("demo", help="the main job (see README)")
    demo.add_argument("--out", default="runs/demo")
    demo.add_argument("--seeds", type=int, default=2)
    demo.add_argument("--iterations", type=int, default=100)
    demo.set_defaults(func=_demo)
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

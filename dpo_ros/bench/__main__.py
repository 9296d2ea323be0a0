"""``python -m dpo_ros.bench [update --task T]``: runnable benchmarks, ratios against same-run baselines."""
from __future__ import annotations

import argparse
import sys

from . import update_timing


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m dpo_ros.bench", description=__doc__)
    sub = parser.add_subparsers(dest="what")
    update = sub.add_parser("update", help="DPO.update phases on recorded batches")
    update.add_argument("--task", default="minigolf")
    update.add_argument("--repeats", type=int, default=7)
    update.add_argument("--warmup", type=int, default=20, help="DPO updates before the second recorded batch")
    args = parser.parse_args(argv)
    if args.what in (None, "update"):
        update_timing.run(getattr(args, "task", "minigolf"), getattr(args, "repeats", 7), getattr(args, "warmup", 20))
    return 0


if __name__ == "__main__":
    sys.exit(main())

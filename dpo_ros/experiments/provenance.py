"""Which code produced a result, and when: the commit and date every summary.json and results row names."""
from __future__ import annotations

import datetime
import subprocess
from pathlib import Path

_SOURCE = Path(__file__).resolve().parents[2]
RESULT_SOURCES = ("dpo_ros", "sim_bridge", "config", "setup.py")  # what a result can depend on (docs/ cannot)


def code_commit() -> str:
    """``git rev-parse --short HEAD`` of the dpo_ros checkout, ``-dirty`` when the tracked code or config that
    results depend on differs from it (documentation does not count); ``unknown`` outside a git checkout."""
    def git(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(["git", "-C", str(_SOURCE), *args], capture_output=True, text=True)

    try:
        head = git("rev-parse", "--short", "HEAD")
    except OSError:  # no git on this machine
        return "unknown"
    if head.returncode != 0:
        return "unknown"
    dirty = git("diff", "--quiet", "HEAD", "--", *RESULT_SOURCES).returncode != 0
    return head.stdout.strip() + ("-dirty" if dirty else "")


def today() -> str:
    return datetime.datetime.now(datetime.timezone.utc).date().isoformat()


def stamp() -> dict:
    return {"commit": code_commit(), "date": today()}

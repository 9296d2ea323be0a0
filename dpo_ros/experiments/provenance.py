"""Which code produced a result, and when: the commit and date every summary.json and results row names."""
from __future__ import annotations

import datetime
import subprocess
from pathlib import Path

_SOURCE = Path(__file__).resolve().parents[2]


def code_commit() -> str:
    """``git rev-parse --short HEAD`` of the dpo_ros checkout, ``-dirty`` when tracked files differ from it;
    ``unknown`` for an installed copy outside a git checkout."""
    def git(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(["git", "-C", str(_SOURCE), *args], capture_output=True, text=True)

    try:
        head = git("rev-parse", "--short", "HEAD")
    except OSError:  # no git on this machine
        return "unknown"
    if head.returncode != 0:
        return "unknown"
    dirty = git("diff", "--quiet", "HEAD", "--").returncode != 0
    return head.stdout.strip() + ("-dirty" if dirty else "")


def today() -> str:
    return datetime.datetime.now(datetime.timezone.utc).date().isoformat()


def stamp() -> dict:
    return {"commit": code_commit(), "date": today()}

"""Write the report of the last ``mutmut run``: counts per status, then every mutant no test killed, with its diff.

Run from the repository root after ``mutmut run`` (``make mutation`` does both):

    .venv/bin/python tools/mutation_report.py mutation-report.txt

A survivor is a planted bug that every selected test let pass: either a test
is missing, or the mutant is equivalent (behaves like the original) — the diff
says which. Timeouts count as killed by mutmut's own score but are listed too;
mutants not checked (a partial run) are only counted.
"""
from __future__ import annotations

import subprocess
import sys
from collections import Counter
from datetime import datetime, timezone
from pathlib import Path

from mutmut.mutation.diff_apply import get_diff_for_mutant  # mutmut 3.8.1 (requirements-mutation.txt)


def mutant_statuses() -> dict[str, str]:
    """name -> status of every mutant, killed ones included (``mutmut results --all true``)."""
    out = subprocess.run([sys.executable, "-m", "mutmut", "results", "--all", "true"], capture_output=True,
                         text=True, check=True).stdout
    statuses = {}
    for line in out.splitlines():
        name, sep, status = line.strip().rpartition(": ")
        if sep and "__mutmut_" in name:
            statuses[name] = status
    return statuses


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    statuses = mutant_statuses()
    if not statuses:
        print("no mutmut results: run `make mutation` first", file=sys.stderr)
        return 1
    counts = Counter(statuses.values())
    # "not checked": outside the MUTANTS patterns of a partial run, or the run was stopped; counted only.
    listed = sorted(name for name, status in statuses.items() if status not in ("killed", "not checked"))
    lines = [f"mutmut report, {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC: {len(statuses)} mutants",
             ", ".join(f"{status} {n}" for status, n in sorted(counts.items())), ""]
    for name in listed:
        lines += [f"## {name}: {statuses[name]}", get_diff_for_mutant(name).rstrip(), ""]
    Path(argv[1]).write_text("\n".join(lines) + "\n")
    print(f"{argv[1]}: {len(statuses)} mutants, {counts.get('survived', 0)} survived; "
          + ", ".join(f"{status} {n}" for status, n in sorted(counts.items())))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))

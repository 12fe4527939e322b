"""Run mypy on packages and fail when a package has more errors than its recorded budget.

The budgets are in ``pyproject.toml``, ``[tool.hermite-heart.mypy-budget]`` (package -> most
errors allowed; 0: clean). ``./run test`` runs this after ``ruff``::

    python tools/mypy_budget.py            # every package in the table
    python tools/mypy_budget.py shared     # one

Exit status 1 when a package is over its budget (its errors are printed), 0 otherwise. A package
under its budget is reported with the lower number to record, so the budget only goes down.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FOUND = re.compile(r"^Found (\d+) errors? in \d+ files?")


def budgets(pyproject: Path = ROOT / "pyproject.toml") -> dict[str, int]:
    """package -> most mypy errors allowed, from ``[tool.hermite-heart.mypy-budget]``."""
    table = tomllib.loads(pyproject.read_text())["tool"]["hermite-heart"]["mypy-budget"]
    return {str(k): int(v) for k, v in table.items()}


def count_errors(package: str) -> tuple[int, str]:
    """(number of errors, mypy's output) of ``mypy <package>`` run from the repository root."""
    proc = subprocess.run(
        [sys.executable, "-m", "mypy", package], cwd=ROOT, capture_output=True, text=True, check=False
    )
    out = proc.stdout + proc.stderr
    if proc.returncode not in (0, 1):  # 2: mypy itself failed (a crash, a bad config)
        raise SystemExit(f"mypy {package} failed to run (exit {proc.returncode}):\n{out}")
    errors = sum(1 for line in out.splitlines() if ": error:" in line)
    for line in out.splitlines():
        m = FOUND.match(line)
        if m:
            errors = int(m.group(1))
    return errors, out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("packages", nargs="*", help="packages to check (default: every one with a budget)")
    args = ap.parse_args(argv)
    table = budgets()
    unknown = [p for p in args.packages if p not in table]
    if unknown:
        ap.error(f"no budget for {unknown}: add them to [tool.hermite-heart.mypy-budget] in pyproject.toml")
    failed = False
    for package in args.packages or list(table):
        errors, out = count_errors(package)
        budget = table[package]
        if errors > budget:
            failed = True
            print(out.rstrip())
            print(f"mypy {package}: {errors} errors, over its budget of {budget}: fix the new ones")
        elif errors < budget:
            print(f"mypy {package}: {errors} errors (budget {budget}: lower it to {errors})")
        else:
            print(f"mypy {package}: {errors} errors (budget {budget})")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

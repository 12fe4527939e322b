"""Mutation pass over the numerical core: mutmut's mutants, run by a forking runner.

mutmut (2.x, installed into .venv for this only; not a project dependency) generates the
mutants (``mutmut.list_mutations`` / ``mutmut.mutate``: numbers, operators, keywords,
names, arguments, ...). Its own runner starts a Python process per mutant, about 2–6 s of
imports each on the 2-core machine; here the heavy libraries (numpy, scipy, numba, pytest)
are imported once and every mutant runs its tight test selection in a forked child, which
imports the project modules fresh from the mutated file. Run it on a *copy* of the tree
(it rewrites the modules in place and restores them):

    cp -r <tree without .git/.venv> /tmp/mut && cd /tmp/mut
    nice /work/main/.venv/bin/python benchmarks/mutation_pass.py --out mutants.json

A mutant is *killed* when its test selection fails (or errors, or times out) and *survives*
when it passes. Prints the catch rate per module and every survivor as a diff line.
``--every k`` runs a fixed sample (every k-th mutant in mutmut's order) when the CPU budget
does not allow all; ``--survivors-of earlier.json`` re-runs only an earlier pass's survivors
(to show that the tests added for them kill them).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time

PLAN = {
    "shared/hermite.py": ["tests/shared/test_hermite_basis.py", "tests/shared/test_hermite_pins.py"],
    "solver_service/mechanics/materials/neo_hookean.py": [
        "tests/solver/test_material_closed_forms.py",
        "tests/solver/test_materials.py",
    ],
    "solver_service/mechanics/materials/mooney_rivlin.py": [
        "tests/solver/test_material_closed_forms.py",
        "tests/solver/test_materials.py",
    ],
    "solver_service/mechanics/materials/guccione.py": [
        "tests/solver/test_material_closed_forms.py",
        "tests/solver/test_materials.py",
    ],
    "solver_service/mechanics/materials/holzapfel_ogden.py": [
        "tests/solver/test_material_closed_forms.py",
        "tests/solver/test_materials.py",
    ],
    "shared/cavity.py": ["tests/shared/test_cavity_quadrature.py", "tests/shared/test_cavity_gradient.py"],
    "solver_service/fem/assembly.py": ["tests/solver/test_reference_kernel.py"],
}


def run_child(tests: list[str], timeout: float) -> str:
    pid = os.fork()
    if pid == 0:  # child: quiet, fresh project imports from the (mutated) files
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        import pytest

        code = pytest.main(["-x", "-q", "-p", "no:cacheprovider", *tests])
        os._exit(int(code))
    t0 = time.monotonic()
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            code = os.waitstatus_to_exitcode(status)
            return "survived" if code == 0 else "killed"
        if time.monotonic() - t0 > timeout:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            return "killed (timeout)"
        time.sleep(0.02)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--modules", default=",".join(PLAN))
    ap.add_argument("--timeout", type=float, default=60.0)
    ap.add_argument("--out", default="mutants.json")
    ap.add_argument("--every", type=int, default=1, help="run every k-th mutant only (a fixed sample)")
    ap.add_argument("--survivors-of", help="re-run only the survivors listed in this earlier --out file")
    args = ap.parse_args()
    os.environ.update(
        PYTEST_DISABLE_PLUGIN_AUTOLOAD="1",
        HERMITE_HEART_KERNEL="reference",  # pin the numpy reference, not the compiled kernels
        PYTHONDONTWRITEBYTECODE="1",
        OMP_NUM_THREADS="1",
        OPENBLAS_NUM_THREADS="1",
    )
    sys.dont_write_bytecode = True
    sys.path.insert(0, os.getcwd())
    import numpy  # noqa: F401  (imported once, inherited by every child)
    import pytest  # noqa: F401
    import scipy.linalg
    import scipy.sparse.linalg  # noqa: F401

    try:
        import numba  # noqa: F401
    except ImportError:  # pragma: no cover
        pass
    from mutmut import Context, list_mutations, mutate

    report = {}
    only = None
    if args.survivors_of:
        with open(args.survivors_of) as fh:
            earlier = json.load(fh)
        only = {
            p: {(r["line"], r["new"]) for r in v["rows"] if r["verdict"] == "survived"}
            for p, v in earlier.items()
        }
        args.modules = ",".join(only)
    for path in args.modules.split(","):
        tests = PLAN[path]
        with open(path) as fh:
            original = fh.read()
        assert run_child(tests, args.timeout) == "survived", f"{path}: tests fail without mutation"
        ids = list_mutations(Context(source=original, filename=path))[:: args.every]
        rows = []
        t0 = time.perf_counter()
        try:
            for mid in ids:
                mutated, n = mutate(Context(source=original, filename=path, mutation_id=mid))
                if n == 0:
                    continue
                if only is not None:
                    lines = mutated.splitlines()
                    new_line = lines[mid.line_number].strip() if mid.line_number < len(lines) else ""
                    if (mid.line_number + 1, new_line) not in only[path]:
                        continue
                with open(path, "w") as fh:
                    fh.write(mutated)
                verdict = run_child(tests, args.timeout)
                old = (
                    original.splitlines()[mid.line_number]
                    if mid.line_number < len(original.splitlines())
                    else ""
                )
                new = (
                    mutated.splitlines()[mid.line_number]
                    if mid.line_number < len(mutated.splitlines())
                    else ""
                )
                rows.append(
                    {"line": mid.line_number + 1, "verdict": verdict, "old": old.strip(), "new": new.strip()}
                )
        finally:
            with open(path, "w") as fh:
                fh.write(original)
        killed = sum(r["verdict"].startswith("killed") for r in rows)
        report[path] = {
            "mutants": len(rows),
            "killed": killed,
            "seconds": time.perf_counter() - t0,
            "rows": rows,
        }
        print(f"{path}: {killed}/{len(rows)} killed ({time.perf_counter() - t0:.0f} s)", flush=True)
        for r in rows:
            if r["verdict"] == "survived":
                print(f"  SURVIVED line {r['line']}: {r['old']!r} -> {r['new']!r}", flush=True)
        with open(args.out, "w") as fh:
            json.dump(report, fh, indent=1)
    total = sum(v["mutants"] for v in report.values())
    killed = sum(v["killed"] for v in report.values())
    print(f"TOTAL: {killed}/{total} killed ({100 * killed / max(total, 1):.1f} %)")


if __name__ == "__main__":
    main()

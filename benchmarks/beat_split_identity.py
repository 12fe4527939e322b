"""Behaviour unchanged by the beat split (issue 27): an old tree's beats beside this tree's.

``PYTHONPATH=. python benchmarks/beat_split_identity.py --base DIR [--cases lv,biv] [--t-end S]
[--stop-at S] [--keep DIR]``

``DIR`` is the tree before the split, e.g. ``git archive 79d5c7e | tar -x -C /tmp/base``. Each
case's request is built once by this tree's builders (both trees run the same JSON):

- ``lv``: the solver tests' human LV (``tests/solver/lv_beat_fixture.py``, 6x3x1, Lumens,
  Newton-Krylov, the first-beat fit);
- ``biv``: the biventricular reproduction default (``reproduce jafari2019 --mesh biventricular
  --quick``'s healthy request);
- ``4ch`` (not in the default ``--cases``): the idealised four-chamber one (``reproduce jafari2019
  --anatomy idealised --quick``), with FE atria activated 0.12 s before the ventricles;
- ``lv-newton``, ``lv-anderson`` (not in the default): the LV by full Newton, and by modified
  Newton with Anderson acceleration (5), the coupled strategies the other cases do not run.

Per case, every run a fresh child process with ``PYTHONPATH`` = its tree, each stopped once an
accepted step reaches ``--t-end`` (default 0.05 s):

1. the old tree straight to t_end;
2. this tree straight to t_end;
3. the old tree stopped at ``--stop-at`` (default t_end / 2): its partial solution is the old
   code's checkpoint (``beat.resume``, version 1 or 2), written and read back as the service's NPZ;
4. the old tree resuming that checkpoint to t_end;
5. this tree resuming the same checkpoint to t_end.

It prints the largest absolute difference of (2) from (1) and of (5) from (4) over every stored state
(nodal parameters, pressure field), every series (volumes, pressures, flows, valves, dt, Newton
counts), the cavity volumes, the Gauss-point fields and the per-beat metrics, and exits 1 if any
exceeds 1e-10 (the issue's bound: the split moves code, not arithmetic, so the same operations
on the same values give the same bits; 1e-10 leaves room only for a reordered sum).
For information it also prints (5) against (1), without the solver-effort counts
(tests/solver/test_beat_resume.py ``EFFORT``: with Newton-Krylov a resumed process has no old
factor to precondition GMRES with, so it factorises where the uninterrupted run iterated, and
the states differ at GMRES's tolerance, not bit for bit; that bound is the resume test's 1e-8).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CASES = ("lv", "biv")  # the default; "4ch", "lv-newton", "lv-anderson" too on request
# the LV cases: (solver.strategy, other solver settings); None: the fixture's own (Newton-Krylov)
LV_STRATEGY = {
    "lv": (None, {}),
    "lv-newton": ("newton", {}),
    "lv-anderson": ("modified-newton", {"anderson": 5}),
}
BOUND = 1e-10
EFFORT = {"newton_iterations", "factorisations", "krylov_iterations", "residual"}
TIMING = {"wall_s", "peak_memory_mb"}


def build_request(case: str) -> dict:
    """The beat request (a plain dict) of ``case``, by this tree's builders."""
    if case in LV_STRATEGY:
        sys.path.insert(0, str(ROOT / "tests" / "solver"))
        from lv_beat_fixture import beat_request

        strategy, extra = LV_STRATEGY[case]
        req = beat_request() if strategy is None else beat_request(strategy=strategy)
        req["solver"].update(extra)
        return req
    from solver_service.reproduction import jafari2019 as jf
    from solver_service.reproduction.protocol import jafari_request

    mesh_name = {"biv": "biventricular", "4ch": "four-chamber"}[case]
    opts = jf.Options(out=Path(tempfile.gettempdir()), mesh=mesh_name, anatomy="idealised", quick=True)
    mesh, _, _ = jf.prepare(opts)
    return jafari_request(
        mesh,
        beats=1,
        dt_s=opts.dt_s,
        dt_max_s=2.0 * opts.dt_s,
        prerun_beats=opts.prerun_beats,
        fit=opts.fit,
        label="healthy",
    )


def worker(request_path: str, out_path: str, t_end: float, resume_path: str | None) -> None:
    """Child: run one request with the solver on ``PYTHONPATH`` until ``t_end``; write its NPZ."""
    from threadpoolctl import threadpool_limits

    from shared.documents import document_files
    from shared.documents.simulation_request import SimulationRequest
    from shared.documents.solution_document import SolutionDocument
    from solver_service.simulate import run_simulation

    req = SimulationRequest.from_dict(document_files.load(request_path))
    resume = None
    if resume_path is not None:
        resume = SolutionDocument.from_dict(document_files.loads_npz(Path(resume_path).read_bytes()))
    last = {"t": -1.0}

    def progress(p):
        if p.get("accepted"):
            last["t"] = p["t"]

    def stop():
        return last["t"] >= t_end - 1e-9

    with threadpool_limits(limits=1):
        sol = run_simulation(req, progress=progress, should_stop=stop, resume_from=resume)
    Path(out_path).write_bytes(document_files.dumps_npz(sol.to_dict()))


def run_child(
    tree: Path, request_path: Path, out: Path, t_end: float, resume: Path | None = None
) -> tuple[float, float]:
    """Run the worker in a child process on ``tree``: (wall, CPU) seconds of the child."""
    import resource

    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", str(request_path), "--out", str(out)]
    cmd += ["--t-end", str(t_end)] + ([] if resume is None else ["--resume", str(resume)])
    t0, r0 = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
    proc = subprocess.run(cmd, env=env, cwd=str(tree), capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{tree}: run failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.perf_counter() - t0, (r1.ru_utime + r1.ru_stime) - (r0.ru_utime + r0.ru_stime)


def load(path: Path):
    from shared.documents.document_files import loads_npz
    from shared.documents.solution_document import SolutionDocument

    return SolutionDocument.from_dict(loads_npz(path.read_bytes()))


def difference(a, b, effort: bool = True) -> tuple[float, str]:
    """(largest |a − b|, where) over states, series, cavity volumes, Gauss fields, beat metrics."""
    worst = (0.0, "every value equal")

    def put(name, x, y):
        nonlocal worst
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        if x.shape != y.shape:
            raise AssertionError(f"{name}: shapes {x.shape} and {y.shape}")
        d = float(np.max(np.abs(x - y), initial=0.0))
        if d > worst[0]:
            worst = (d, name)

    for name in ("time", "load_fraction", "parameters", "pressure_field"):
        put(name, getattr(a, name), getattr(b, name))
    if effort:
        put("newton_iterations", a.newton_iterations, b.newton_iterations)
    for label, da, db in (
        ("series", a.series, b.series),
        ("cavity_volumes", a.cavity_volumes, b.cavity_volumes),
        ("gauss_fields", a.gauss_fields, b.gauss_fields),
    ):
        if set(da) != set(db):
            raise AssertionError(f"{label}: keys {sorted(set(da) ^ set(db))} in one only")
        for key in da:
            if effort or key not in EFFORT:
                put(f"{label}.{key}", da[key], db[key])
    ba, bb = a.beat["beats"], b.beat["beats"]
    if len(ba) != len(bb):
        raise AssertionError(f"beats: {len(ba)} and {len(bb)}")
    for i, (x, y) in enumerate(zip(ba, bb, strict=True)):
        for ch, m in x["chambers"].items():
            for key, v in m.items():
                if isinstance(v, float):
                    put(f"beats[{i}].{ch}.{key}", v, y["chambers"][ch][key])
        skip = TIMING | {"chambers"} | (set() if effort else {"newton_iterations", "factorisations"})
        if {k: v for k, v in x.items() if k not in skip} != {k: v for k, v in y.items() if k not in skip}:
            raise AssertionError(f"beats[{i}]: per-beat counts differ")
    if a.outcome != b.outcome:
        raise AssertionError(f"outcome {a.outcome} and {b.outcome}")
    return worst


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    ap.add_argument("--resume", help=argparse.SUPPRESS)
    ap.add_argument("--base", required=False, help="the tree before the split")
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated from lv, biv, 4ch")
    ap.add_argument("--t-end", type=float, default=0.05, help="simulated time of each run (s)")
    ap.add_argument("--stop-at", type=float, default=None, help="the old checkpoint's time (s; t_end/2)")
    ap.add_argument("--keep", help="a folder for the requests and solutions (kept; reused if there)")
    args = ap.parse_args(argv)
    if args.worker:
        worker(args.worker, args.out, args.t_end, args.resume)
        return 0
    if not args.base:
        ap.error("--base DIR (the tree before the split) is required")
    base = Path(args.base).resolve()
    folder = Path(args.keep or tempfile.mkdtemp(prefix="beat_split_"))
    folder.mkdir(parents=True, exist_ok=True)
    stop_at = args.stop_at if args.stop_at is not None else 0.5 * args.t_end
    print(f"old tree {base}; new tree {ROOT}; t_end {args.t_end} s; checkpoint at {stop_at} s")
    print(f"load average {os.getloadavg()[0]:.2f} (1 min) at the start")
    bad = False
    for case in args.cases.split(","):
        req = folder / f"{case}.request.json"
        if not req.exists():
            req.write_text(json.dumps(build_request(case), default=lambda a: a.tolist()))
        keys = ("old", "new", "old_stopped", "old_resumed", "new_resumed")
        paths = {k: folder / f"{case}.{k}.npz" for k in keys}
        runs = (
            ("old", base, args.t_end, None),
            ("new", ROOT, args.t_end, None),
            ("old_stopped", base, stop_at, None),
            ("old_resumed", base, args.t_end, paths["old_stopped"]),
            ("new_resumed", ROOT, args.t_end, paths["old_stopped"]),
        )
        for key, tree, t_end, resume in runs:
            if key.startswith("new") or not paths[key].exists():
                wall, cpu = run_child(tree, req, paths[key], t_end, resume)
                print(f"  {case} {key:<12} {wall:6.1f} s wall {cpu:6.1f} s CPU")
        old, new, stopped, old_res, new_res = (load(paths[k]) for k in keys)
        r = stopped.beat.get("resume")
        if r is None or r["version"] not in (1, 2):
            raise AssertionError("the old tree's stopped run has no resume block (version 1 or 2)")
        d_new, where_new = difference(old, new)
        d_res, where_res = difference(old_res, new_res)
        d_direct, where_direct = difference(old, new_res, effort=False)
        n = len(old.series["t"]) - 1
        print(
            f"{case}: {n} steps to t = {old.series['t'][-1]:.4f} s, {old.parameters.shape[0]} states; "
            f"max |new - old| = {d_new:.3e} ({where_new}); the old checkpoint (step {r['step']}) "
            f"resumed by each: max |new - old| = {d_res:.3e} ({where_res}); "
            f"(for information: |resumed by new - uninterrupted old| = {d_direct:.3e}, {where_direct})"
        )
        bad |= d_new > BOUND or d_res > BOUND
    print("FAIL" if bad else f"OK: identical to {BOUND:g}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())

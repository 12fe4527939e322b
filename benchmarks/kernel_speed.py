"""Kernel speed: one residual, one tangent, the cavities, the gather/scatter and the linear solves,
old tree beside new, at a realistic beat state.

``PYTHONPATH=. python benchmarks/kernel_speed.py [--cases 4ch,biv] [--base DIR | --base-commit REV]
[--threads 1,2] [--repeat 5] [--t-state 0.12] [--backends mumps,pardiso,superlu,umfpack] [--json OUT]``

The state: the case's default beat request (``benchmarks/beat_speed.py``'s builders: the
idealised four-chamber / biventricular healthy request of ``reproduce jafari2019 --quick``) is run by this
tree's solver to simulated time ``--t-state`` (default 0.12 s: the ejection phase, all four
chambers active), and the last (x, P) its coupled body was evaluated at is kept
(``--cache``, default ``$TMPDIR/kernel_speed``; reused on later runs).

Then, per tree (old: ``--base`` or ``git archive`` of ``--base-commit``, default the main branch's
``main``; new: this tree), a fresh child process with ``PYTHONPATH`` = that tree builds the body
and prints, per element-thread count (``HERMITE_HEART_THREADS``), the best of ``--repeat`` in
process-CPU and wall milliseconds of:

- ``residual``: ``FEBody.evaluate(x, P, False)`` (what a secant or line-search iteration calls:
  the element kernel, the follower load vectors, the cavity volumes and gradients, gathers and
  scatters);
- ``tangent``: ``FEBody.evaluate(x, P, True)`` (the same and the CSR tangent);
- ``cavities``: ``FEBody.volumes(x, gradient=True)`` (the four volumes, their gradients, scattered);
- ``gather`` / ``scatter``: ``DofMap.gather(x)`` and ``DofMap.vector(Re, all elements)``;

and per linear-solver backend (``LinearSolver``; BLAS threads = each thread count): the first
factorisation (analysis included), a refactorisation of the same pattern, a one-column and a
five-column back-solve. The parent prints them side by side with old/new ratios and the largest
differences new − old of the residual, the tangent, the volumes, their gradients and the load
vectors (relative to the largest entry), and of each thread count against one thread. Finally,
each optional backend's import time in a fresh interpreter. ``--beats lv,biv``: also one
whole beat per case, the same request in both trees, with the metrics' differences.

``--sites lv,biv,4ch``: instead, this tree only, one whole beat per case (``--sites-t-end S``: to
simulated time S) with every ``LinearSolver.back_solve`` and ``factorise`` counted by its caller
(the three innermost frames outside the linear solver): calls, right-hand-side columns, seconds.
This is where a beat's back-solve columns come from (docs/performance.md, fourth pass).

The machine is shared: read ratios from the same run, and the load printed beside them.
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
PARTS = ("residual", "tangent", "cavities", "gather", "scatter")
SOLVES = ("analyse+factor", "refactor", "solve 1", "solve 5")


def _best(fn, repeat: int):
    """(best CPU s, best wall s, last result) of ``repeat`` calls after one untimed call."""
    out = fn()
    cpu = wall = float("inf")
    for _ in range(repeat):
        c0, w0 = time.process_time(), time.perf_counter()
        out = fn()
        cpu, wall = min(cpu, time.process_time() - c0), min(wall, time.perf_counter() - w0)
    return cpu, wall, out


def _body(request_path: str):
    from shared.documents import document_files
    from shared.documents.simulation_request import SimulationRequest
    from solver_service.protocols.beat import build_beat

    req = SimulationRequest.from_dict(document_files.load(request_path))
    model = build_beat(req)
    active = model.beat["active"]
    model.setup.problem.active_eta = model.eta
    model.setup.problem.active_transverse = active.get("transverse_directions", "sheet_and_normal")
    return model


def capture(request_path: str, t_state: float, out: str) -> None:
    """Child: run the beat to ``t_state``; save the last (x, P) the coupled body was evaluated at
    and the active tension and its fibre-stretch slope (E, q) the active law gave there."""
    from shared.documents import document_files
    from shared.documents.simulation_request import SimulationRequest
    from solver_service.mechanics import coupled_body
    from solver_service.simulate import run_simulation

    last: dict = {"t": 0.0}
    orig = coupled_body.FEBody.evaluate

    def spy(self, x, P, with_tangent=True):
        last["x"], last["P"] = np.array(x), np.array(P)
        law = self.problem.active_law
        if law is not None and not getattr(law, "spied", False):

            def recorded(I4, _law=law):
                last["sigma"], last["dsigma"] = (np.array(a) for a in _law(I4))
                return last["sigma"], last["dsigma"]

            recorded.spied = True  # type: ignore[attr-defined]
            self.problem.active_law = recorded
        return orig(self, x, P, with_tangent)

    coupled_body.FEBody.evaluate = spy  # type: ignore[method-assign]

    def progress(p):
        if p.get("accepted"):
            last["t"] = p["t"]
            last["cav"] = p["cavities"]

    req = SimulationRequest.from_dict(document_files.load(request_path))
    run_simulation(req, progress=progress, should_stop=lambda: last["t"] >= t_state - 1e-9)
    np.savez(out, x=last["x"], P=last["P"], t=last["t"], sigma=last["sigma"], dsigma=last["dsigma"])
    print(
        f"  state at t = {last['t']:.3f} s: "
        + ", ".join(f"{k} {c['V_mL']:.1f} mL {c['p_mmHg']:.1f} mmHg" for k, c in last.get("cav", {}).items()),
        flush=True,
    )


def time_tree(
    request_path: str, state_path: str, out: str, threads: list[int], repeat: int, backends: list[str]
):
    """Child: time the parts on this tree's code; write timings (JSON) and results (npz)."""
    from threadpoolctl import threadpool_limits

    from solver_service.mechanics.linear_solver import LinearSolver, available_backends, preload_mumps

    preload_mumps()
    st = np.load(state_path)
    x, P = st["x"], st["P"]
    model = _body(request_path)
    body = model.body
    dm = body.problem.dofmap
    # the active law frozen at the captured tension and slope (its Lumens state lives in a
    # closure of the run): both trees evaluate the same contracting state
    sigma, dsigma = st["sigma"], st["dsigma"]
    body.problem.active_law = lambda I4: (sigma, dsigma)
    res: dict = {"parts": {}, "solves": {}, "load": os.getloadavg()[0]}
    arrays: dict = {}
    for nt in threads:
        os.environ["HERMITE_HEART_THREADS"] = str(nt)
        body.problem._cache.pop("kernel", None)
        with threadpool_limits(limits=1):
            t = {}
            c, w, ev = _best(lambda: body.evaluate(x, P, True), repeat)
            t["tangent"] = (c, w)
            c, w, _ = _best(lambda: body.volumes(x, gradient=True), repeat)
            t["cavities"] = (c, w)
            c, w, loc = _best(lambda: dm.gather(x), repeat)
            t["gather"] = (c, w)
            els = np.arange(loc.shape[0])
            c, w, _ = _best(lambda loc=loc, els=els: dm.vector(loc, els), repeat)
            t["scatter"] = (c, w)
            t["residual"] = _best(lambda: body.evaluate(x, P, False), repeat)[:2]
            ev_r = body.evaluate(x, P, False)
        res["parts"][str(nt)] = t
        arrays[f"R{nt}"] = ev.residual
        arrays[f"Rr{nt}"] = ev_r.residual
        K = ev.tangent
        arrays[f"Kdata{nt}"], arrays[f"Kindptr{nt}"], arrays[f"Kindices{nt}"] = K.data, K.indptr, K.indices
        arrays[f"B{nt}"], arrays[f"V{nt}"], arrays[f"G{nt}"] = ev.B, ev.V, ev.G
        print(
            f"    threads {nt}: " + ", ".join(f"{k} {1e3 * v[0]:.1f}" for k, v in t.items()) + " ms CPU",
            flush=True,
        )
    K = ev.tangent
    rng = np.random.default_rng(1)
    B1 = rng.standard_normal(K.shape[0])
    B5 = rng.standard_normal((K.shape[0], 5))
    have = available_backends()
    for name in backends:
        if name not in have:
            res["solves"][name] = None
            continue
        for nt in threads:
            with threadpool_limits(limits=nt):
                s = LinearSolver(name)
                c0, w0 = time.process_time(), time.perf_counter()
                s.factorise(K)
                first = (time.process_time() - c0, time.perf_counter() - w0)
                fac = _best(lambda s=s: s.factorise(K), max(1, repeat // 2))[:2]
                c1, w1, X1 = _best(lambda s=s: s.back_solve(B1), repeat)
                c5, w5, _ = _best(lambda s=s: s.back_solve(B5), repeat)
            err = float(np.linalg.norm(K @ X1 - B1) / np.linalg.norm(B1))
            res["solves"][f"{name} {nt}"] = {
                "analyse+factor": first,
                "refactor": fac,
                "solve 1": (c1, w1),
                "solve 5": (c5, w5),
                "residual": err,
            }
            print(
                f"    {name}, {nt} BLAS thread(s): factor {fac[0]:.3f} s CPU, solve {1e3 * c1:.1f} ms",
                flush=True,
            )
    np.savez(out + ".npz", **arrays)
    Path(out).write_text(json.dumps(res))


def _rel(a, b) -> float:
    a, b = np.asarray(a), np.asarray(b)
    scale = max(float(np.abs(b).max()) if b.size else 0.0, 1e-300)
    return float(np.abs(a - b).max()) / scale if a.size else 0.0


def _tangent_diff(A: dict, ka: str, B: dict, kb: str) -> float:
    import scipy.sparse as sp

    def csr(d, k):
        n = d[f"Kindptr{k}"].size - 1
        return sp.csr_matrix((d[f"Kdata{k}"], d[f"Kindices{k}"], d[f"Kindptr{k}"]), shape=(n, n))

    Ka, Kb = csr(A, ka), csr(B, kb)
    return float(abs(Ka - Kb).max()) / float(abs(Kb).max())


def compare(new: dict, new_k: str, old: dict, old_k: str) -> dict:
    out = {"tangent": _tangent_diff(new, new_k, old, old_k)}
    for key, label in (
        ("R", "residual (with tangent)"),
        ("Rr", "residual alone"),
        ("V", "volumes"),
        ("G", "volume gradients"),
        ("B", "load vectors"),
    ):
        out[label] = _rel(new[f"{key}{new_k}"], old[f"{key}{old_k}"])
    return out


def _old_tree(a, tmp: Path) -> Path:
    if a.base:
        return Path(a.base).resolve()
    dest = tmp / f"tree_{a.base_commit}"
    if not (dest / "solver_service").is_dir():
        dest.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(
            ["git", "-C", str(ROOT), "archive", a.base_commit], capture_output=True, check=True
        )
        subprocess.run(["tar", "-x", "-C", str(dest)], input=archive.stdout, check=True)
    return dest


def _child(tree: Path, args: list[str], timeout: float) -> None:
    env = dict(os.environ, PYTHONPATH=str(tree))
    cmd = [sys.executable, str(Path(__file__).resolve()), *args]
    proc = subprocess.run(cmd, env=env, cwd=str(tree), timeout=timeout, text=True, capture_output=True)
    sys.stdout.write(proc.stdout)
    if proc.returncode != 0:
        raise SystemExit(f"child on {tree} failed:\n{proc.stderr[-3000:]}")


def whole_beat(case: str, cache: Path, trees: dict, timeout: float) -> dict:
    """One beat of ``case``'s default request (``beat_speed.build_request``), the *same* request
    in the old and the new tree (``beat_speed.run_child``): CPU, iterations and the metrics'
    differences new − old (what the kernels' round-off does to a whole beat)."""
    from beat_speed import _line, build_request, run_child
    from beat_speed import compare as compare_beats

    from shared.documents import document_files

    path = cache / f"{case}_beat_request.json"
    if not path.exists():
        document_files.save(build_request(case), path)
    runs = {}
    for tag in ("old", "new"):
        runs[tag] = run_child(trees[tag], path, None, timeout)
        print(_line(tag, runs[tag]) + f"  (load {os.getloadavg()[0]:.1f})", flush=True)
    diff = compare_beats(runs["old"], runs["new"])
    print(f"  {case} beat, CPU old/new {runs['old']['cpu_s'] / runs['new']['cpu_s']:.2f}x; new − old: ")
    print("    " + ", ".join(f"{k} {d:+.3g} ({p:+.2g} %)" for k, (d, p) in diff.items()), flush=True)
    return {"runs": runs, "diff": diff}


def import_costs(backends: list[str]) -> dict:
    modules = {
        "mumps": "mumps",
        "pardiso": "pypardiso",
        "umfpack": "kvxopt.umfpack",
        "superlu": "scipy.sparse.linalg",
    }
    out = {}
    for name in backends:
        code = f"import time; t = time.perf_counter(); import {modules[name]}; print(time.perf_counter() - t)"
        p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        out[name] = float(p.stdout.strip()) if p.returncode == 0 and p.stdout.strip() else None
    return out


def call_sites(case: str, t_end: float | None) -> dict:
    """One beat of ``case`` in this process with the linear solver's calls counted by caller:
    ``{"back_solve": {site: [calls, columns, s]}, "factorise": {site: [calls, s]}, ...}``."""
    import collections
    import traceback

    from shared.documents.simulation_request import SimulationRequest
    from solver_service.mechanics import linear_solver as ls
    from solver_service.simulate import run_simulation

    sys.path.insert(0, str(ROOT / "benchmarks"))
    from beat_speed import build_request

    solves: dict = collections.defaultdict(lambda: [0, 0, 0.0])
    factors: dict = collections.defaultdict(lambda: [0, 0.0])
    orig_solve, orig_factor = ls.LinearSolver.back_solve, ls.LinearSolver.factorise

    def site() -> str:
        frames = [f for f in traceback.extract_stack()[:-2] if "linear_solver" not in f.filename]
        return " < ".join(f"{Path(f.filename).name}:{f.name}" for f in reversed(frames[-3:]))

    def back_solve(self, b):
        t = time.perf_counter()
        x = orig_solve(self, b)
        rec = solves[site()]
        rec[0] += 1
        rec[1] += 1 if np.ndim(b) == 1 else np.shape(b)[1]
        rec[2] += time.perf_counter() - t
        return x

    def factorise(self, K):
        t = time.perf_counter()
        orig_factor(self, K)
        rec = factors[site()]
        rec[0] += 1
        rec[1] += time.perf_counter() - t

    last = {"t": 0.0}

    def progress(p):
        if p.get("accepted"):
            last["t"] = p["t"]

    req = SimulationRequest.from_dict(build_request(case))
    ls.LinearSolver.back_solve, ls.LinearSolver.factorise = back_solve, factorise  # type: ignore[method-assign]
    try:
        w0, c0 = time.perf_counter(), time.process_time()
        sol = run_simulation(
            req, progress=progress, should_stop=lambda: t_end is not None and last["t"] >= t_end - 1e-9
        )
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    finally:
        ls.LinearSolver.back_solve, ls.LinearSolver.factorise = orig_solve, orig_factor  # type: ignore[method-assign]
    return {
        "wall_s": wall,
        "cpu_s": cpu,
        "newton": int(sum(sol.series["newton_iterations"])),
        "steps": len(sol.series["t"]) - 1,
        "back_solve": dict(solves),
        "factorise": dict(factors),
        "load": os.getloadavg()[0],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--child", nargs="*", help=argparse.SUPPRESS)
    ap.add_argument("--cases", default="4ch,biv")
    ap.add_argument("--base", help="the old tree (a checkout); default: git archive of --base-commit")
    ap.add_argument("--base-commit", default="main")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--t-state", type=float, default=0.12)
    ap.add_argument("--backends", default="mumps,pardiso,superlu,umfpack")
    ap.add_argument("--cache", default=str(Path(tempfile.gettempdir()) / "kernel_speed"))
    ap.add_argument("--timeout", type=float, default=1800.0)
    ap.add_argument(
        "--beats", default="", help="also whole beats, the same request in both trees (lv, biv, 4ch)"
    )
    ap.add_argument(
        "--sites", default="", help="instead: back-solve/factorise calls by caller over one beat per case"
    )
    ap.add_argument(
        "--sites-t-end", type=float, default=None, help="--sites: stop at this simulated time (s)"
    )
    ap.add_argument("--json", help="write everything here")
    a = ap.parse_args()
    if a.sites:
        sys.path.insert(0, str(ROOT))
        out = {}
        for case in [c.strip() for c in a.sites.split(",") if c.strip()]:
            r = out[case] = call_sites(case, a.sites_t_end)
            print(
                f"{case}: wall {r['wall_s']:.1f} s, CPU {r['cpu_s']:.1f} s, {r['steps']} steps, "
                f"{r['newton']} iterations (load {r['load']:.1f})"
            )
            for k, (n, cols, t) in sorted(r["back_solve"].items(), key=lambda kv: -kv[1][1]):
                print(f"  back-solve calls {n:5d} columns {cols:5d} {t:7.2f} s  {k}")
            for k, (n, t) in sorted(r["factorise"].items(), key=lambda kv: -kv[1][1]):
                print(f"  factorise  calls {n:5d}               {t:7.2f} s  {k}")
        if a.json:
            Path(a.json).write_text(json.dumps(out, indent=1))
        return
    threads = [int(t) for t in a.threads.split(",")]
    backends = [b.strip() for b in a.backends.split(",") if b.strip()]
    if a.child:
        if a.child[0] == "capture":
            capture(a.child[1], float(a.child[2]), a.child[3])
        else:
            time_tree(a.child[1], a.child[2], a.child[3], threads, a.repeat, backends)
        return
    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from beat_speed import build_request

    from shared.documents import document_files

    cache = Path(a.cache)
    cache.mkdir(parents=True, exist_ok=True)
    old = _old_tree(a, cache)
    trees = {"old": old, "new": ROOT}
    report: dict = {"load_start": os.getloadavg(), "old_tree": str(old), "cases": {}}
    print(f"old tree {old}; load {os.getloadavg()[0]:.2f}, {os.cpu_count()} cores", flush=True)
    for case in [c.strip() for c in a.cases.split(",") if c.strip()]:
        req_path = cache / f"{case}_request.json"
        state_path = cache / f"{case}_state_{a.t_state:g}.npz"
        if not req_path.exists():
            document_files.save(build_request(case), req_path)
        if not state_path.exists():
            print(f"{case}: running the beat to t = {a.t_state} s for the state", flush=True)
            _child(ROOT, ["--child", "capture", str(req_path), str(a.t_state), str(state_path)], a.timeout)
        results = {}
        for tag in ("old", "new"):
            print(f"{case}, {tag} tree:", flush=True)
            out = cache / f"{case}_{tag}.json"
            child = ["--child", "time", str(req_path), str(state_path), str(out)]
            _child(
                trees[tag],
                [*child, "--threads", a.threads, "--repeat", str(a.repeat), "--backends", a.backends],
                a.timeout,
            )
            results[tag] = (json.loads(out.read_text()), dict(np.load(str(out) + ".npz")))
        (ro, ao), (rn, an) = results["old"], results["new"]
        n = ao["R1"].size if "R1" in ao else 0  # the free unknowns
        print(
            f"\n{case} (n_free {n}); CPU ms, best of {a.repeat} "
            f"(load old {ro['load']:.1f}, new {rn['load']:.1f})"
        )
        print(f"  {'part':12s} {'threads':>7s} {'old':>9s} {'new':>9s} {'old/new':>8s}")
        for nt in map(str, threads):
            for p in PARTS:
                o, nw = ro["parts"][nt][p][0], rn["parts"][nt][p][0]
                print(f"  {p:12s} {nt:>7s} {1e3 * o:9.2f} {1e3 * nw:9.2f} {o / nw:8.2f}")
        for key in rn["solves"]:
            if rn["solves"][key] is None or ro["solves"].get(key) is None:
                print(f"  {key}: not installed")
                continue
            for p in SOLVES:
                o, nw = ro["solves"][key][p][0], rn["solves"][key][p][0]
                print(f"  {key + ' ' + p:28s} {1e3 * o:9.1f} {1e3 * nw:9.1f} {o / nw:8.2f}")
        diffs = {f"new {nt} vs old 1": compare(an, nt, ao, "1") for nt in map(str, threads)}
        diffs |= {f"new {nt} vs new 1": compare(an, nt, an, "1") for nt in map(str, threads[1:])}
        for k, d in diffs.items():
            print(
                f"  max |difference| / max |value|, {k}: " + ", ".join(f"{n_} {v:.1e}" for n_, v in d.items())
            )
        report["cases"][case] = {"old": ro, "new": rn, "differences": diffs}
    for case in [c.strip() for c in a.beats.split(",") if c.strip()]:
        report["beats"] = report.get("beats", {})
        report["beats"][case] = whole_beat(case, cache, trees, a.timeout)
    report["import_s"] = import_costs(backends)
    print(
        "import (fresh interpreter, s): "
        + ", ".join(f"{k} {'-' if v is None else f'{v:.2f}'}" for k, v in report["import_s"].items())
    )
    report["load_end"] = os.getloadavg()
    if a.json:
        Path(a.json).write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()

"""Assembly benchmark: ms per element of one evaluation, compiled kernels vs the numpy reference.

Issue 9 "Done when": on the LV template 16×10×3 (480 elements, ≈16k unknowns; mixed u–p with
continuous pressure and the stabilisation of Land P2/P3, 4³ Gauss points, land-helix fibres,
15 kPa endocardial follower pressure and 60 kPa static active tension: Land P3 at λ = 1), with Holzapfel–Ogden
and with anisotropic Guccione, in ONE run:

* tangent + residual and residual only (the line search's path), ms per element, compiled
  (serial and with ``HERMITE_HEART_THREADS`` element threads, each with
  ``HERMITE_HEART_BLAS_THREADS`` BLAS threads inside the kernels) and reference, wall clock
  (min of ``--repeat``) and process CPU time (the honest figure on a machine shared with
  other work; with threads CPU time sums over them), and the speed-up once more from compiled
  and reference calls alternated ``--repeat`` times (the same conditions for both: the figure
  to quote on a machine whose speed drifts);
* peak memory of one evaluation: ``tracemalloc`` peak (numpy allocations: the kernels'
  work arrays are numpy-allocated too) and the sampled RSS growth above the resident set;
* first-call JIT cost: a fresh process compiles with an empty numba cache (cold) and then
  loads the cache (warm), first call minus a steady call.

BLAS runs single-threaded outside the kernels (as in a solve: ``run_simulation`` limits it).
Run: ``.venv/bin/python benchmarks/assembly.py``
(``--quick`` for the 8×6×2 LV, ``--no-reference`` to skip the slow numpy path).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
import tracemalloc
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from shared.physiology.defaults import HO_JAFARI  # noqa: E402

HO = HO_JAFARI.parameters()  # physiology.md §1.2 ventricle


def _problem(circ: int, long: int, trans: int):
    from solver_service import land
    from solver_service.simulate import build

    return build(land.problem3(circ, long, trans)).problem


def _with_material(pr, name: str):
    from solver_service import land
    from solver_service.mechanics.materials import Guccione, HolzapfelOgden
    from solver_service.mechanics.problem import MaterialRegion

    mat = HolzapfelOgden(**HO) if name == "holzapfel_ogden" else Guccione(**land.GUCCIONE_P1)
    S0, _ = mat.stress_tangent(np.eye(3)[None], np.eye(3)[None])
    region = MaterialRegion(np.arange(pr.space.n_elements), mat, float(S0[0, 0, 0]))
    return dataclasses.replace(pr, regions=[region], _cache={})


def _state(pr, seed: int = 0):
    """A deformed state: a small random displacement and pressure (every term is exercised)."""
    rng = np.random.default_rng(seed)
    x = np.zeros(pr.n_dofs)
    x[pr.dofmap.free] = 1e-3 * rng.normal(size=pr.dofmap.n_free)
    return x


def _time(fn, repeat: int):
    walls, cpus = [], []
    for _ in range(repeat):
        w, c = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return min(walls), min(cpus)


def _time_interleaved(fa, fb, repeat: int):
    """Min wall and CPU of ``fa`` and of ``fb`` called alternately ``repeat`` times each.

    On a shared machine the speed changes over seconds (another tenant, clock); timing the two
    one after the other puts them in different conditions, alternating puts them in the same.
    """
    ta, tb = [], []
    for _ in range(repeat):
        for fn, acc in ((fa, ta), (fb, tb)):
            w, c = time.perf_counter(), time.process_time()
            fn()
            acc.append((time.perf_counter() - w, time.process_time() - c))
    return tuple(min(t[k] for t in acc) for acc in (ta, tb) for k in (0, 1))


def _rss_peak(fn) -> tuple[float, float]:
    """(tracemalloc peak, sampled RSS growth) of one call, MiB."""
    import psutil

    proc = psutil.Process()
    base = proc.memory_info().rss
    peak = [base]
    done = threading.Event()

    def sample():
        while not done.is_set():
            peak[0] = max(peak[0], proc.memory_info().rss)
            time.sleep(0.002)

    th = threading.Thread(target=sample)
    th.start()
    tracemalloc.start()
    tracemalloc.reset_peak()
    try:
        fn()
        _, tpeak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
        done.set()
        th.join()
    return tpeak / 2**20, (peak[0] - base) / 2**20


def _jit_probe() -> None:
    """Child process: first and steady evaluation on a small LV (prints JSON)."""
    from solver_service.mechanics.problem import evaluate

    pr = _problem(4, 2, 1)
    x = _state(pr)
    t0 = time.perf_counter()
    evaluate(pr, x, 1.0)
    evaluate(pr, x, 1.0, with_tangent=False)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    evaluate(pr, x, 1.0)
    evaluate(pr, x, 1.0, with_tangent=False)
    steady = time.perf_counter() - t0
    print(json.dumps({"first_s": first, "steady_s": steady}))


def _jit_times() -> dict[str, float]:
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "HERMITE_HEART_THREADS": "1"}
        for label in ("cold", "warm"):
            res = subprocess.run(
                [sys.executable, __file__, "--jit-probe"], env=env, capture_output=True, text=True, check=True
            )
            d = json.loads(res.stdout.strip().splitlines()[-1])
            out[label] = d["first_s"] - d["steady_s"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mesh", default="16,10,3", help="LV circumferential,longitudinal,transmural")
    ap.add_argument("--quick", action="store_true", help="the 8x6x2 LV")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", default="1,2", help="element-loop thread counts to time")
    ap.add_argument("--blas", default="1,2", help="BLAS thread counts inside the kernels to time")
    ap.add_argument("--materials", default="holzapfel_ogden,guccione")
    ap.add_argument("--no-reference", action="store_true")
    ap.add_argument("--no-jit", action="store_true")
    ap.add_argument("--jit-probe", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--json", action="store_true", help="also print the figures as JSON")
    args = ap.parse_args()
    if args.jit_probe:
        _jit_probe()
        return
    from threadpoolctl import threadpool_limits

    from solver_service.mechanics.problem import evaluate

    circ, long, trans = (8, 6, 2) if args.quick else tuple(int(v) for v in args.mesh.split(","))
    threads = [(int(t), int(b)) for t in args.threads.split(",") for b in args.blas.split(",")]
    print(f"LV {circ}x{long}x{trans}; machine: {os.cpu_count()} cores (shared: see the CPU columns)")
    t0 = time.perf_counter()
    base = _problem(circ, long, trans)
    E = base.space.n_elements
    dm = base.dofmap
    print(f"{E} elements, {dm.n_free} free unknowns, nnz {dm.nnz}, setup {time.perf_counter() - t0:.1f} s")
    results = {"mesh": [circ, long, trans], "elements": E, "materials": {}}
    with threadpool_limits(limits=1, user_api="blas"):
        for name in args.materials.split(","):
            pr = _with_material(base, name)
            x = _state(pr)
            res = {}
            ms = 1e3 / E
            for nt, nb in threads:
                os.environ["HERMITE_HEART_THREADS"] = str(nt)
                os.environ["HERMITE_HEART_BLAS_THREADS"] = str(nb)
                pr.kernel = "compiled"
                evaluate(pr, x, 1.0)  # JIT / cache load, buffers, colouring
                evaluate(pr, x, 1.0, with_tangent=False)
                w, c = _time(lambda pr=pr, x=x: evaluate(pr, x, 1.0), args.repeat)
                wr, cr = _time(lambda pr=pr, x=x: evaluate(pr, x, 1.0, with_tangent=False), 2 * args.repeat)
                res[f"compiled_t{nt}_b{nb}"] = {
                    "tangent_wall": w * ms,
                    "tangent_cpu": c * ms,
                    "residual_wall": wr * ms,
                    "residual_cpu": cr * ms,
                }
            os.environ["HERMITE_HEART_THREADS"] = "1"
            os.environ["HERMITE_HEART_BLAS_THREADS"] = "1"
            tpk, rss = _rss_peak(lambda pr=pr, x=x: evaluate(pr, x, 1.0))
            res["compiled_memory_mib"] = {"tracemalloc_peak": tpk, "rss_growth": rss}
            if not args.no_reference:
                pr.kernel = "reference"
                ref = evaluate(pr, x, 1.0)
                w, c = _time(lambda pr=pr, x=x: evaluate(pr, x, 1.0), max(1, args.repeat - 1))
                wr, cr = _time(lambda pr=pr, x=x: evaluate(pr, x, 1.0, with_tangent=False), args.repeat)
                res["reference"] = {
                    "tangent_wall": w * ms,
                    "tangent_cpu": c * ms,
                    "residual_wall": wr * ms,
                    "residual_cpu": cr * ms,
                }
                tpk, rss = _rss_peak(lambda pr=pr, x=x: evaluate(pr, x, 1.0))
                res["reference_memory_mib"] = {"tracemalloc_peak": tpk, "rss_growth": rss}
                pr.kernel = "compiled"
                new = evaluate(pr, x, 1.0)
                dK = abs(new.tangent - ref.tangent).max() / abs(ref.tangent).max()
                dR = np.abs(new.residual - ref.residual).max() / np.abs(ref.residual).max()
                res["max_rel_diff"] = {"tangent": float(dK), "residual": float(dR)}
                # the speed-up from alternating compiled and reference calls (same conditions)
                both = {}
                for part, kw in (("tangent", {}), ("residual", {"with_tangent": False})):

                    def run(kernel, pr=pr, x=x, kw=kw):
                        pr.kernel = kernel
                        evaluate(pr, x, 1.0, **kw)

                    cw, cc, rw, rc = _time_interleaved(
                        lambda run=run: run("compiled"), lambda run=run: run("reference"), args.repeat
                    )
                    both[f"{part}_wall"], both[f"{part}_cpu"] = rw / cw, rc / cc
                pr.kernel = "compiled"
                res["interleaved_speedup"] = both
            results["materials"][name] = res
            _print(name, res, threads)
    if not args.no_jit:
        jit = _jit_times()
        results["jit_s"] = jit
        print(f"first-call JIT (small LV, fresh process): cold cache {jit['cold']:.1f} s, ", end="")
        print(f"warm cache {jit['warm']:.2f} s")
    if args.json:
        print(json.dumps(results, indent=1))


def _print(name, res, threads) -> None:
    print(f"\n{name}: ms per element (wall min / process CPU)")
    rows = [(f"compiled, {nt} el. x {nb} BLAS thr", res[f"compiled_t{nt}_b{nb}"]) for nt, nb in threads]
    if "reference" in res:
        rows.append(("numpy reference", res["reference"]))
    print(f"  {'':30s} {'tangent+residual':>20s} {'residual only':>20s}")
    for label, r in rows:
        print(
            f"  {label:30s} {r['tangent_wall']:9.3f} / {r['tangent_cpu']:8.3f} "
            f"{r['residual_wall']:9.3f} / {r['residual_cpu']:8.3f}"
        )
    if "reference" in res:
        c, r = res["compiled_t1_b1"], res["reference"]
        sp = {k: r[k] / c[k] for k in c}
        print(
            f"  speed-up compiled (1 thread) vs reference: tangent+residual {sp['tangent_wall']:.1f}x wall / "
            f"{sp['tangent_cpu']:.1f}x CPU, residual {sp['residual_wall']:.1f}x wall / "
            f"{sp['residual_cpu']:.1f}x CPU"
        )
        sp = res["interleaved_speedup"]
        print(
            "  same, compiled and reference calls alternated (the figure to quote): tangent+residual "
            f"{sp['tangent_wall']:.1f}x wall / {sp['tangent_cpu']:.1f}x CPU, residual "
            f"{sp['residual_wall']:.1f}x wall / {sp['residual_cpu']:.1f}x CPU"
        )
        d = res["max_rel_diff"]
        print(
            f"  compiled vs reference: max rel diff tangent {d['tangent']:.1e}, residual {d['residual']:.1e}"
        )
    m = res["compiled_memory_mib"]
    line = (
        "  peak memory of one tangent+residual evaluation: compiled "
        f"{m['tracemalloc_peak']:.0f} MiB traced / {m['rss_growth']:.0f} MiB RSS growth"
    )
    if "reference_memory_mib" in res:
        m = res["reference_memory_mib"]
        line += f"; reference {m['tracemalloc_peak']:.0f} / {m['rss_growth']:.0f} MiB"
    print(line)


if __name__ == "__main__":
    main()

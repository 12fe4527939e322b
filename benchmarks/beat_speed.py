"""Beat speed: 9d2aa3b's solver beside this tree's on the same beat requests, in one process tree.

``PYTHONPATH=. python benchmarks/beat_speed.py [--quick] [--cases lv,biv,4ch] [--base DIR]
[--rounds N] [--t-end S] [--json OUT]``

Cases (one beat each; the requests are built once, by this tree's builders; the old tree runs the
same request with the solver block and fixed time steps 9d2aa3b's builders gave it,
:func:`base_request`, since it knows neither ``beat.step_control`` nor this tree's defaults):

- ``lv``: the human LV of ``examples/beat_lv.py`` (6x3x1, its defaults but ``--transverse
  sheet_and_normal``, 1 beat);
- ``biv``: the biventricular reproduction default (``reproduce jafari2019 --mesh biventricular
  --quick``'s healthy request);
- ``4ch``: the idealised four-chamber reproduction (``reproduce jafari2019 --anatomy idealised
  --quick``'s healthy request; the default until 2026-12-25).

Every run is a fresh child process (``PYTHONPATH`` = the tree it measures), old and new
alternating (round 0 old first, round 1 new first, ...), so the two see the same machine. Per
run it prints wall and CPU seconds (the child's), time steps, Newton and Krylov iterations,
factorisations, back-solves, peak RSS and per FE chamber EDV, ESV, peak pressure and work; then
per case the ratio old/new (minimum wall and CPU over the rounds) and the differences of the
metrics (new − old). ``--quick``: the LV only. ``--t-end S``: stop each run at simulated time S
(a fraction of the beat; the metrics are then the last state's volumes and pressures).
Before timing, each tree runs the LV for 2 ms untimed (``--no-warm`` skips it) so that numba's
kernel cache is compiled.
``--base DIR``: the old tree (default ``/work/wt/base9d2``, a ``git worktree`` of 9d2aa3b).

``--time-scheme bdf2``, ``--dt-scale F``: the new tree's request with ``beat.time_scheme`` bdf2
(and the Lumens C step ``exact``, :func:`variant`) and/or ``dt_s``, ``dt_max_s`` times F: the
dt-refinement study of docs/performance.md ("Fourth pass") is ``--only new --cases biv`` at
F = 0.25, 0.5, 1, 2 for each scheme.

``--resume-check``: instead, this tree only, per case: the beat straight to ``--t-end``
(default 0.05 s) and stopped at half of it, checkpointed through the service's NPZ and
resumed to it; prints the largest absolute difference of the two over every stored state,
series and cavity volume (0 when the resume block carries the solver's memory: the factor by
its origin and the secant's pairs, protocols/solver_memory.py) and exits 1 otherwise.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CASES = ("lv", "biv", "4ch")
# What 9d2aa3b's builders put in these requests where this tree's differ: its solver block
# (examples/beat_lv.py: Newton-Krylov at 1e-6; the reproduction: modified Newton at 1e-8) and its
# fixed step rule (no beat.step_control, which 9d2aa3b's parser rejects; dt_max_s 5 / 6 ms).
BASE_SOLVER = {
    "lv": {"max_iterations": 20, "rtol": 1e-6, "linear_solver": "auto", "strategy": "newton-krylov"},
    "biv": {"max_iterations": 20, "rtol": 1e-8, "linear_solver": "auto", "strategy": "modified-newton"},
}
BASE_SOLVER["4ch"] = BASE_SOLVER["biv"]
BASE_STEPS = {"lv": (0.001, 0.005, 0.55), "biv": (0.003, 0.006, 0.35), "4ch": (0.003, 0.006, 0.35)}


def build_request(case: str) -> dict:
    """The beat request (a plain dict) of ``case``, by this tree's builders."""
    if case == "lv":
        sys.path.insert(0, str(ROOT / "examples"))
        from beat_lv import beat_request

        # the transverse active stress through the wall too (the LV's old default): the old tree's
        # request parser does not know beat.active.transverse_directions
        return beat_request((6, 3, 1), beats=1, transverse="sheet_and_normal")
    from solver_service.reproduction import jafari2019 as jf
    from solver_service.reproduction.protocol import jafari_request

    opts = jf.Options(
        out=Path(tempfile.gettempdir()),
        mesh="biventricular" if case == "biv" else "four-chamber",
        anatomy="idealised",  # the idealised templates: this benchmark's recorded beats
        quick=True,
    )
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


def base_request(case: str, request: dict) -> dict:
    """The request 9d2aa3b's builders made for ``case``: ``request`` (this tree's) with the old
    solver block and fixed steps (:data:`BASE_SOLVER`, :data:`BASE_STEPS`); the physics and mesh
    are the same."""
    old = copy.deepcopy(request)
    old["solver"] = dict(BASE_SOLVER[case])
    beat = old["beat"]
    beat.pop("step_control", None)
    beat["dt_s"], beat["dt_max_s"], beat["relaxed_after_s"] = BASE_STEPS[case]
    return old


def variant(request: dict, scheme: str, scale: float) -> dict:
    """``request`` with ``beat.time_scheme`` ``scheme`` (bdf2 also integrates the Lumens C
    exactly over a step, ``beat.active.c_update`` exact: the Euler C step's lag is first order)
    and ``dt_s``, ``dt_max_s`` times ``scale``."""
    out = copy.deepcopy(request)
    beat = out["beat"]
    if scheme != "euler":
        beat["time_scheme"] = scheme
        beat["active"]["c_update"] = "exact"
    beat["dt_s"] *= scale
    beat["dt_max_s"] *= scale
    return out


def worker(request_path: str, out_path: str, t_end: float | None) -> None:
    """Child: run one request with the solver on ``PYTHONPATH``; write the figures as JSON."""
    import resource

    from shared.documents import document_files
    from shared.documents.simulation_request import SimulationRequest
    from solver_service.simulate import run_simulation

    req = SimulationRequest.from_dict(document_files.load(request_path))
    last = {"t": 0.0}

    def progress(p):
        if p.get("accepted"):
            last["t"] = p["t"]
            last["cavities"] = p["cavities"]

    def stop():
        return t_end is not None and last["t"] >= t_end - 1e-9

    w0, c0 = time.perf_counter(), time.process_time()
    sol = run_simulation(req, progress=progress, should_stop=stop)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    series = sol.series
    n_steps = len(series["t"]) - 1
    chambers = {}
    for b in sol.beat["beats"][:1]:
        for ch, m in b["chambers"].items():
            if m.get("fe"):
                chambers[ch] = {k: m[k] for k in ("edv", "esv", "peak_pressure", "work_kpa_ml") if k in m}
    if not chambers and "cavities" in last:  # a fraction of a beat: the last state
        for ch, c in last["cavities"].items():
            chambers[ch] = {"V_end": c["V_mL"], "p_end": c["p_mmHg"]}
    out = {
        "outcome": sol.outcome,
        "failure": None if sol.failure is None else str(sol.failure)[:300],
        "wall_s": wall,
        "cpu_s": cpu,
        "steps": n_steps,
        "newton": int(sum(series["newton_iterations"])),
        "krylov": int(sol.timings.get("krylov_iterations", 0)),
        "factorisations": int(sol.timings.get("factorisations", 0)),
        "back_solves": int(sol.timings.get("back_solves", 0)),
        "factor_s": float(sol.timings.get("factorisation_s", 0.0)),
        "solve_s": float(sol.timings.get("solve_s", 0.0)),
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "t_end": float(series["t"][-1]),
        "chambers": chambers,
        "n_dofs": sol.n_dofs,
        "tree": str(Path(run_simulation.__code__.co_filename).parents[1]),
        "inflation": {k: v for k, v in sol.beat["inflation"].items() if k in ("wall_s", "factorisations")},
        "series": {k: [float(v) for v in series[k]] for k in ("t", "newton_iterations", "factorisations")},
    }
    Path(out_path).write_text(json.dumps(out))


def resume_check(case: str, t_end: float, scheme: str = "euler", scale: float = 1.0) -> float:
    """Largest |resumed − straight| of ``case``'s beat to ``t_end`` (s), stopped at t_end / 2
    (the request as :func:`variant` makes it)."""
    import numpy as np

    from shared.documents.document_files import dumps_npz, loads_npz
    from shared.documents.simulation_request import SimulationRequest
    from shared.documents.solution_document import SolutionDocument
    from solver_service.simulate import run_simulation

    req = SimulationRequest.from_dict(variant(build_request(case), scheme, scale))

    def run(until: float, resume=None):
        last = {"t": -1.0}

        def progress(p):
            if p.get("accepted"):
                last["t"] = p["t"]

        return run_simulation(
            req, progress=progress, should_stop=lambda: last["t"] >= until - 1e-9, resume_from=resume
        )

    straight = run(t_end)
    partial = SolutionDocument.from_dict(loads_npz(dumps_npz(run(0.5 * t_end).to_dict())))
    resumed = run(t_end, partial)
    diffs = [0.0]
    for name in ("time", "parameters", "pressure_field", "newton_iterations"):
        a, b = np.asarray(getattr(straight, name)), np.asarray(getattr(resumed, name))
        diffs.append(float(np.max(np.abs(a - b))) if a.shape == b.shape else float("inf"))
    for one, two in ((straight.series, resumed.series), (straight.cavity_volumes, resumed.cavity_volumes)):
        for key, a in one.items():
            b = two.get(key)
            diffs.append(
                float(np.max(np.abs(a - b), initial=0.0))
                if b is not None and a.shape == b.shape
                else float("inf")
            )
    return max(diffs)


def run_child(tree: Path, request_path: Path, t_end: float | None, timeout: float) -> dict:
    with tempfile.NamedTemporaryFile(suffix=".json", delete=False) as f:
        out = f.name
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", str(request_path), "--out", out]
    if t_end is not None:
        cmd += ["--t-end", str(t_end)]
    proc = subprocess.run(cmd, env=env, cwd=str(tree), capture_output=True, text=True, timeout=timeout)
    if proc.returncode != 0:
        raise RuntimeError(f"{tree}: run failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    res = json.loads(Path(out).read_text())
    os.unlink(out)
    return res


def _line(tag: str, r: dict) -> str:
    ch = "  ".join(
        f"{c.upper()} " + " ".join(f"{k} {v:.4g}" for k, v in m.items()) for c, m in r["chambers"].items()
    )
    return (
        f"  {tag:<4} wall {r['wall_s']:7.1f} s  CPU {r['cpu_s']:7.1f} s  steps {r['steps']:4d}  "
        f"Newton {r['newton']:5d}  Krylov {r['krylov']:5d}  fact {r['factorisations']:4d}  "
        f"solves {r['back_solves']:5d}  peak {r['peak_rss_mb']:6.0f} MB  [{r['outcome']}]\n       {ch}"
    )


def compare(old: dict, new: dict) -> dict:
    """Differences new − old of every chamber metric: absolute and relative (%)."""
    out = {}
    for c, m in old["chambers"].items():
        for k, v in m.items():
            w = new["chambers"].get(c, {}).get(k)
            if w is not None:
                out[f"{c}.{k}"] = (w - v, 100.0 * (w - v) / abs(v) if v else float("nan"))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    ap.add_argument("--quick", action="store_true", help="the human LV only")
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated from lv, biv, 4ch")
    ap.add_argument("--base", default="/work/wt/base9d2", help="the old tree (9d2aa3b worktree)")
    ap.add_argument("--rounds", type=int, default=1, help="old/new pairs per case (alternating order)")
    ap.add_argument("--t-end", type=float, default=None, help="stop each run at this simulated time (s)")
    ap.add_argument("--timeout", type=float, default=3600.0, help="per run (s)")
    ap.add_argument("--only", choices=("old", "new"), help="run one tree only")
    ap.add_argument("--no-warm", action="store_true", help="skip the untimed kernel-compiling run per tree")
    ap.add_argument("--json", help="write all runs here")
    ap.add_argument("--resume-check", action="store_true", help="stopped and resumed vs straight (this tree)")
    ap.add_argument(
        "--time-scheme", choices=("euler", "bdf2"), default="euler", help="the new run's beat.time_scheme"
    )
    ap.add_argument("--dt-scale", type=float, default=1.0, help="the new run's dt_s and dt_max_s times this")
    a = ap.parse_args()
    if a.worker:
        worker(a.worker, a.out, a.t_end)
        return
    sys.path.insert(0, str(ROOT))
    cases = ["lv"] if a.quick else [c.strip() for c in a.cases.split(",") if c.strip()]
    bad = [c for c in cases if c not in CASES]
    if bad:
        raise SystemExit(f"--cases: unknown {bad}; choose from {CASES}")
    if a.resume_check:
        worst = 0.0
        for case in cases:
            d = resume_check(case, 0.05 if a.t_end is None else a.t_end, a.time_scheme, a.dt_scale)
            print(f"{case}: max |resumed - straight| = {d:.3e}", flush=True)
            worst = max(worst, d)
        raise SystemExit(0 if worst == 0.0 else 1)
    trees = {"old": Path(a.base).resolve(), "new": ROOT}
    if not (trees["old"] / "solver_service").is_dir():
        raise SystemExit(f"--base {a.base}: no solver_service/ there (git -C REPO worktree add DIR 9d2aa3b)")
    from shared.documents import document_files

    tmp = Path(tempfile.mkdtemp(prefix="beat_speed_"))
    report: dict = {"load_start": os.getloadavg(), "cases": {}}
    if not a.no_warm:
        # numba compiles its kernels once per tree (cache=True, beside the sources): a first
        # run in a fresh worktree spends 60-80 s of CPU compiling, which is no beat's cost
        lv = build_request("lv")
        warm = {"new": tmp / "warm.json", "old": tmp / "warm_base.json"}
        document_files.save(lv, warm["new"])
        document_files.save(base_request("lv", lv), warm["old"])
        for tag, tree in trees.items():
            if not a.only or tag == a.only:
                run_child(tree, warm[tag], 0.002, a.timeout)
        print(f"warmed the kernels' cache of both trees (load {os.getloadavg()[0]:.1f})", flush=True)
    for case in cases:
        req = build_request(case)
        paths = {"new": tmp / f"{case}.json", "old": tmp / f"{case}_base.json"}
        document_files.save(variant(req, a.time_scheme, a.dt_scale), paths["new"])
        document_files.save(base_request(case, req), paths["old"])
        print(f"{case}: requests {paths['old']} (old), {paths['new']} (new)  (load {os.getloadavg()[0]:.1f})")
        runs: dict[str, list] = {"old": [], "new": []}
        for rnd in range(a.rounds):
            order = ("old", "new") if rnd % 2 == 0 else ("new", "old")
            for tag in order:
                if a.only and tag != a.only:
                    continue
                r = run_child(trees[tag], paths[tag], a.t_end, a.timeout)
                r["load"] = os.getloadavg()[0]
                runs[tag].append(r)
                print(_line(tag, r) + f"  (load {r['load']:.1f})", flush=True)
        entry = {"runs": runs}
        if runs["old"] and runs["new"]:
            o, n = runs["old"], runs["new"]
            wall = min(r["wall_s"] for r in o) / min(r["wall_s"] for r in n)
            cpu = min(r["cpu_s"] for r in o) / min(r["cpu_s"] for r in n)
            diff = compare(o[0], n[0])
            entry.update(ratio_wall=wall, ratio_cpu=cpu, diff=diff)
            print(f"  {case}: old/new wall {wall:.2f}x  CPU {cpu:.2f}x")
            print("  new − old: " + ", ".join(f"{k} {d:+.4g} ({p:+.3f} %)" for k, (d, p) in diff.items()))
        report["cases"][case] = entry
    report["load_end"] = os.getloadavg()
    if a.json:
        Path(a.json).write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()

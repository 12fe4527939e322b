"""FE corners of the envelope: full FE reproductions at its extremes, against its surrogate (issue 25).

A corner is a swept point at an extreme of the venous compliances (C_sv, C_pv each at its
smallest or largest), with the FE infarct's own law and the LV at full strength (the FE heart as
it is: the other laws have no FE counterpart). Its calibrated circulation and heart scale (the
surrogate's fit of the healthy row) are run on the FE heart, healthy and infarct
(:func:`~.jafari2019.reproduce`, the mesh scaled by :func:`~.fe_heart.scaled_mesh`). The FE
healthy row against the paper's is the surrogate's error in holding the row there, and the FE
infarct effects against the surrogate's periodic reading are its error in the effects: together
the envelope's measured tolerance.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

from .calibrate import PAPER_HEALTHY, ROW, _reusable, _table_row, effects, overrides, with_fitted
from .fe_heart import scaled_reference
from .paper_rows import PAPER_EFFECTS

NEAR = " (nearest the paper)"  # the label of the FE run nearest the paper (corners_md)
EFFECT_KEYS = (
    "total_work_pct",
    "lv_peak_pressure_pct",
    "rv_work_pct",
    "lv_work_pct",
    "min_aortic_pressure_pct",
)


def corner_outcomes(outcomes: list, n: int = 4) -> list:
    """Up to ``n`` calibrated FE-law outcomes at the strongest LV, C_sv and C_pv each at an extreme;
    where an extreme's point did not calibrate, the calibrated point nearest it on the grid (by
    grid steps) stands in for it."""
    fe = [o for o in outcomes if o.point.law == "FE"]
    if not fe:
        return []
    top = max(o.point.lv_scale for o in fe)
    fe = [o for o in fe if o.point.lv_scale == top]
    sv = sorted({o.point.c_sv for o in fe})
    pv = sorted({o.point.c_pv for o in fe})
    ok = [o for o in fe if o.success]
    rank = {id(o): (sv.index(o.point.c_sv), pv.index(o.point.c_pv)) for o in ok}
    targets = list(dict.fromkeys((a, b) for a in (0, len(sv) - 1) for b in (0, len(pv) - 1)))
    exact = {t: o for t in targets for o in ok if rank[id(o)] == t}
    taken = {id(o) for o in exact.values()}
    chosen: list = []
    for t in targets:
        if t in exact:
            chosen.append(exact[t])
            continue
        free = [o for o in ok if id(o) not in taken]
        if free:
            best = min(free, key=lambda o: _steps(rank[id(o)], t))
            chosen.append(best)
            taken.add(id(best))
    return chosen[:n]


def nearest_paper(outcomes: list):
    """The calibrated FE-law outcome at the strongest LV whose periodic effects (total work, LV
    peak, RV work) are nearest the paper's (Euclidean, percentage points); None if none has
    them. The FE run there checks the surrogate where the envelope comes closest to the paper."""
    keys = EFFECT_KEYS[:3]
    fe = [o for o in outcomes if o.point.law == "FE"]
    if not fe:
        return None
    top = max(o.point.lv_scale for o in fe)  # the FE heart as it is (as corner_outcomes)
    fe = [o for o in fe if o.point.lv_scale == top and o.success and all(k in o.periodic for k in keys)]
    if not fe:
        return None
    return min(fe, key=lambda o: sum((o.periodic[k] - PAPER_EFFECTS[k]) ** 2 for k in keys))


def _steps(a: tuple[int, int], b: tuple[int, int]) -> int:
    """Grid steps between two (C_sv, C_pv) rank pairs."""
    return abs(a[0] - b[0]) + abs(a[1] - b[1])


def corner_runs(
    opts, outcomes: list, src, n: int = 4, only=None, concurrent: bool = True
) -> list[dict[str, Any]]:
    """Run the FE corners (:func:`corner_outcomes`) in ``opts.out/cornerK`` (a finished run with the
    same options is reused; ``only``: the corner numbers K to run, e.g. to share them between
    processes); returns one record per corner (FE rows and effects, the surrogate's).

    ``concurrent``: every corner's reproduction at once, each in its own Python process
    (:func:`run_concurrently`), instead of one after another: on the shared machine each case
    process gets a share of the cores, so the corners' wall time is about one corner's rather than
    the sum (on an idle machine with as many cores as case processes, the same)."""
    out = Path(opts.out)
    picked = corner_outcomes(outcomes, n)
    near = nearest_paper(outcomes) if n > 0 else None
    if near is not None and all(o is not near for o in picked):
        picked.append(near)  # one more FE run, where the envelope comes closest to the paper
    chosen = [(k, o) for k, o in enumerate(picked, start=1) if only is None or k in only]
    runs = []
    for k, o in chosen:
        p = o.point
        heart = replace(
            src.base, sv=replace(src.base.sv, compliance=p.c_sv), pv=replace(src.base.pv, compliance=p.c_pv)
        )
        circ = overrides(with_fitted(heart, o.calibration), src.circulation)
        circ.setdefault("sv", {})["compliance"] = p.c_sv
        circ.setdefault("pv", {})["compliance"] = p.c_pv
        scale = float(o.calibration.get("heart_scale", 1.0))
        ref = scaled_reference(opts, scale, out / f"corner{k}_mesh.npz")
        runs.append(replace(opts, out=out / f"corner{k}", circulation=circ, reference=ref))
    provs = run_concurrently(runs) if concurrent else [_run(r) for r in runs]
    done = []
    for (k, o), run_opts, prov in zip(chosen, runs, provs, strict=True):
        p = o.point
        scale = float(o.calibration.get("heart_scale", 1.0))
        fe = {c: _table_row(prov["summaries"][c]) for c in ("healthy", "infarct")}
        fe_eff = effects(fe["healthy"], fe["infarct"])
        done.append({
            "corner": k, "c_sv": p.c_sv, "c_pv": p.c_pv, "heart_scale": scale,
            "circulation": run_opts.circulation,
            "run": str(run_opts.out), "fe": fe, "fe_effects": fe_eff, "surrogate_effects": o.periodic,
            "row_error_pct": {q: 100.0 * (fe["healthy"][q] / PAPER_HEALTHY[q] - 1.0) for q in ROW},
            "effect_error_points": {q: fe_eff[q] - o.periodic[q] for q in EFFECT_KEYS},
            "periodicity": prov.get("periodicity"), "wall_s": prov.get("wall_s"),
            "nearest_paper": o is near,
        })  # fmt: skip
    return done


def _run(run_opts) -> dict:
    from . import jafari2019

    return _reusable(run_opts) or jafari2019.reproduce(run_opts)


def run_concurrently(runs: list) -> list[dict]:
    """The provenance of each reproduction in ``runs`` (``jafari2019.Options``), the unfinished ones
    run at once, each in a fresh Python process (``python -m`` this module on its pickled options;
    a fresh process rather than a thread, because each reproduction forks its own case workers).
    Its stderr goes to ``OUT.log`` beside its folder; a failed run raises RuntimeError naming it."""
    import pickle
    import subprocess
    import sys

    procs = {}
    for i, r in enumerate(runs):
        if _reusable(r) is not None:
            continue
        out = Path(r.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        job = out.parent / f"{out.name}.options.pkl"
        job.write_bytes(pickle.dumps(replace(r, progress=False, interrupt=None)))
        log = (out.parent / f"{out.name}.log").open("w")
        procs[i] = (subprocess.Popen([sys.executable, "-m", __name__, str(job)], stdout=log, stderr=log), log)
    for i, (proc, log) in procs.items():
        rc = proc.wait()
        log.close()
        if rc != 0:
            raise RuntimeError(f"the FE run in {runs[i].out} failed (exit {rc}); see {runs[i].out}.log")
    provs = [_reusable(r) for r in runs]
    missing = [str(r.out) for r, p in zip(runs, provs, strict=True) if p is None]
    if missing:
        raise RuntimeError(f"no finished reproduction in {', '.join(missing)}")
    return [p for p in provs if p is not None]


def _effects(e: dict[str, float]) -> str:
    return " / ".join(f"{e[q]:+.1f}" for q in EFFECT_KEYS[:3])


def corners_md(done: list[dict[str, Any]]) -> str:
    """The FE corners against the surrogate, and the measured tolerance (Markdown)."""
    if not done:
        return "\nNo FE corners were run (--envelope-corners 0 or --quick).\n"
    lines = [
        "",
        "## FE corners (healthy + infarct FE runs at the calibrated circulation and heart scale)",
        "",
        "| corner | C_sv | C_pv | heart scale | FE healthy vs the row (LV work, RV work, LV peak, lowest) % "
        "| FE effects total / LV peak / RV (%) | surrogate effects (%) |",
        "|---|---|---|---|---|---|---|",
    ]
    for d in done:
        fe, su = d["fe_effects"], d["surrogate_effects"]
        lines.append(
            f"| {d['corner']}{NEAR if d.get('nearest_paper') else ''} | {d['c_sv']:g} | {d['c_pv']:g} | "
            f"{d['heart_scale']:.4f} | "
            + ", ".join(f"{d['row_error_pct'][q]:+.2f}" for q in ROW)
            + f" | {_effects(fe)} | {_effects(su)} |"
        )
    row_tol = max(abs(v) for d in done for v in d["row_error_pct"].values())
    eff_tol = max(abs(d["effect_error_points"][q]) for d in done for q in EFFECT_KEYS[:3])
    lines += [
        "",
        f"Measured tolerance over {len(done)} FE runs: the surrogate holds the healthy row on the FE heart "
        f"to {row_tol:.1f} % (largest miss of the four numbers), and its periodic infarct effects (total, LV "
        f"peak, RV work) agree with FE to {eff_tol:.1f} percentage points.",
        "",
    ]
    return "\n".join(lines)


__all__ = ["corner_outcomes", "corner_runs", "corners_md", "nearest_paper", "run_concurrently"]


if __name__ == "__main__":  # one corner's reproduction, from run_concurrently (its pickled options)
    import pickle
    import sys

    from . import jafari2019

    jafari2019.reproduce(pickle.loads(Path(sys.argv[1]).read_bytes()))

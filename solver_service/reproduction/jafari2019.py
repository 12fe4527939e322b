"""``reproduce jafari2019``: healthy and acute-infarct hearts beating side by side, Table 3.

Steps (issue 12, ``../shared/docs/physiology.md`` §0, §2.6, §4, §5):

1. the mesh: the ``biventricular`` template at the chosen resolution (coarse by default:
   ``k=2, rows=3``, 42 elements) or ``four-chamber``; optionally unloaded (§4.2 Klotz or §4.3
   fixed point, :mod:`solver_service.unloading`) so that the beat's passive inflation starts
   from a zero-pressure reference;
2. the infarct element set grown on it (:mod:`.infarct`, ~15 % of the LV wall volume);
3. two requests (:mod:`.protocol`), identical but for the infarct's contractility 0.1, run in
   parallel on a ``ProcessPoolExecutor`` with 2 workers (one per case: the machine's cores);
   each worker writes its solution document (``DIR/healthy.npz``, ``DIR/infarct.npz``) and
   prints throttled progress lines to stderr;
4. ``DIR/table3.csv|md``, ``DIR/pv_loops.png``, ``DIR/metrics.csv`` and
   ``DIR/provenance.json`` (:mod:`.report`).
"""

from __future__ import annotations

import os
import platform
import resource
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from shared import document_files
from shared.errors import DocumentError
from shared.mesh_document import MeshDocument

from . import report
from .infarct import TARGET_FRACTION, grow_infarct
from .protocol import jafari_request, with_element_set, with_fibres

INFARCT_SET = "infarct"
# Template resolutions (biventricular k, rows): coarse (the default and --quick) and its refinement.
RESOLUTIONS = {"coarse": {"k": 2, "rows": 3}, "refined": {"k": 3, "rows": 4}}


@dataclass(frozen=True)
class Options:
    """What ``reproduce jafari2019`` runs; see :func:`reproduce`."""

    out: Path
    mesh: str = "biventricular"
    beats: int = 7
    quick: bool = False
    resolution: str = "coarse"
    unload: str | None = None  # None | "klotz" | "fixed-point"
    workers: int = 2
    dt_s: float = 0.002
    prerun_beats: int = 10
    sigma_scale: float | None = None  # Lumens sigma_act scale (None: protocol.SIGMA_SCALE)
    reference: Path | None = None  # a heart-mesh document to run on instead (e.g. an unloaded one)
    extra: dict[str, Any] = field(default_factory=dict)


def heart_mesh(name: str, resolution: str = "coarse") -> MeshDocument:
    """The template mesh of the reproduction, with nodal fibres (template rule)."""
    from shared.templates import TEMPLATES

    if name not in ("biventricular", "four-chamber"):
        raise DocumentError("mesh", f"must be 'biventricular' or 'four-chamber', got {name!r}")
    if resolution not in RESOLUTIONS:
        raise DocumentError("resolution", f"must be one of {sorted(RESOLUTIONS)}, got {resolution!r}")
    opts = RESOLUTIONS[resolution] if name == "biventricular" else {}
    return with_fibres(TEMPLATES[name](**opts))


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run_case(case: str, request: dict, out_dir: str) -> dict:
    """Worker: run one beat request, save its solution document, return a small summary."""
    from shared.simulation_request import SimulationRequest

    from ..mechanics.linear_solver import LinearSolver  # noqa: F401  (imports numba kernels early)
    from ..protocols.beat import run_beat

    t0 = time.perf_counter()
    req = SimulationRequest.from_dict(request)
    last = [0.0]

    def progress(p: dict) -> None:
        now = time.perf_counter()
        if p.get("accepted") and now - last[0] > 30.0:
            last[0] = now
            cav = ", ".join(
                f"{c.upper()} {v['p_mmHg']:.1f} mmHg {v.get('V_mL', float('nan')):.1f} mL"
                for c, v in p["cavities"].items()
            )
            _log(f"[{case}] {now - t0:6.0f} s  beat {p['beat']}  t = {p['t']:.3f} s  {p['phase']:<22} {cav}")

    sol = run_beat(req, progress=progress)
    path = Path(out_dir) / f"{case}.npz"
    document_files.save(sol.to_dict(), path)
    wall = time.perf_counter() - t0
    _log(f"[{case}] {sol.outcome} after {wall:.0f} s, {len(sol.beat['beats'])} beat(s)")
    return {
        "case": case,
        "outcome": sol.outcome,
        "failure": sol.failure,
        "solution": str(path),
        "request_digest": req.digest(),
        "mesh_digest": sol.mesh_digest,
        "wall_s": wall,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "beats": len(sol.beat["beats"]),
        "n_dofs": sol.n_dofs,
    }


def versions() -> dict[str, str]:
    import numpy
    import scipy

    from .. import __version__

    out = {
        "hermite-heart": __version__,
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "platform": platform.platform(),
    }
    try:
        import numba

        out["numba"] = numba.__version__
    except ImportError:  # pragma: no cover
        pass
    try:
        import subprocess

        out["git"] = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            cwd=Path(__file__).parent,
            timeout=10,
        ).stdout.strip()
    except Exception:  # pragma: no cover - not a checkout
        pass
    return out


def prepare(opts: Options) -> tuple[MeshDocument, dict, dict]:
    """The reference mesh (unloaded if asked) with the infarct set, and the unloading report."""
    unload_info: dict = {}
    if opts.reference is not None:
        from ..unloading.unload import cavity_volumes_ml

        mesh = with_fibres(MeshDocument.from_dict(document_files.load(opts.reference)))
        unload_info = dict(mesh.metadata.get("unloading", {}))
        vols = cavity_volumes_ml(mesh)
        unload_info["volumes_ml"] = {f"{c}_unloaded_ml": vols[c] for c in ("lv", "rv") if c in vols}
        unload_info["reference"] = str(opts.reference)
    else:
        mesh = heart_mesh(opts.mesh, opts.resolution)
    if opts.unload and opts.reference is None:
        from ..unloading.unload import unload_for_reproduction

        mesh, unload_info = unload_for_reproduction(mesh, opts.unload, log=_log)
        document_files.save(mesh.to_dict(), Path(opts.out) / f"unloaded_{opts.unload}.npz")
    region = grow_infarct(mesh, TARGET_FRACTION)
    mesh = with_element_set(mesh, INFARCT_SET, region.elements)
    return mesh, region.to_dict(), unload_info


def reproduce(opts: Options) -> dict:
    """Run healthy and infarct, write the outputs, return the provenance dict."""
    t0 = time.perf_counter()
    out = Path(opts.out)
    out.mkdir(parents=True, exist_ok=True)
    beats = 1 if opts.quick else opts.beats
    mesh, region, unload_info = prepare(opts)
    _log(
        f"mesh {opts.mesh} ({opts.resolution}): {mesh.n_elements} elements; infarct "
        f"{len(region['elements'])} elements = {100 * region['fraction']:.1f} % of the LV wall volume"
    )
    common = {"beats": beats, "dt_s": opts.dt_s, "prerun_beats": opts.prerun_beats}
    if opts.sigma_scale is not None:
        common["sigma_scale"] = opts.sigma_scale
    requests = {
        "healthy": jafari_request(mesh, label="healthy", **common),
        "infarct": jafari_request(mesh, infarct_set=INFARCT_SET, label="infarct", **common),
    }
    results: dict[str, dict] = {}
    if opts.workers > 1:
        with ProcessPoolExecutor(max_workers=min(opts.workers, 2)) as pool:
            futs = {c: pool.submit(run_case, c, r, str(out)) for c, r in requests.items()}
            for c, f in futs.items():
                results[c] = f.result()
    else:
        for c, r in requests.items():
            results[c] = run_case(c, r, str(out))
    sols = {}
    from shared.solution_document import SolutionDocument

    for c, r in results.items():
        sols[c] = SolutionDocument.from_dict(document_files.load(r["solution"]))
    failed = {c: r["failure"] for c, r in results.items() if not sols[c].beat["beats"]}
    if failed:
        report.write_json({"results": results}, out / "provenance.json")
        raise RuntimeError(f"no completed beat in {sorted(failed)}: {failed}")
    summaries = {c: report.last_beat_summary(s) for c, s in sols.items()}
    unloaded = {k: v for k, v in unload_info.get("volumes_ml", {}).items()}
    rows = report.table_rows(summaries["healthy"], summaries["infarct"], unloaded)
    n_beats = min(s["beats_run"] for s in summaries.values())
    caption = (
        f"Jafari 2019 Table 3, ours vs the paper: {opts.mesh} template ({opts.resolution}, "
        f"{mesh.n_elements} elements), last of {n_beats} beat(s) at dt {1e3 * opts.dt_s:g} ms, "
        f"Lumens sigma_scale {requests['healthy']['beat']['active']['sigma_scale']:g}"
        f"{' (quick: one beat, not a periodic steady state)' if opts.quick else ''}; reference "
        f"{_reference_words(opts, unload_info)}; "
        f"infarct {100 * region['fraction']:.1f} % of the LV wall volume."
    )
    report.write_table(rows, out, caption)
    report.write_pv_loops(sols, out / "pv_loops.png", caption[: caption.index(";")])
    from .metrics import ed_es_metrics

    metrics = {c: ed_es_metrics(mesh, s) for c, s in sols.items()}
    report.write_metrics_csv(metrics, out / "metrics.csv")
    wall = time.perf_counter() - t0
    prov = {
        "reproduction": "jafari2019",
        "options": {k: (str(v) if isinstance(v, Path) else v) for k, v in opts.__dict__.items()},
        "versions": versions(),
        "mesh": {
            "name": opts.mesh,
            "resolution": opts.resolution,
            "elements": mesh.n_elements,
            "digest": mesh.digest(),
        },
        "infarct": region,
        "unloading": unload_info,
        "results": results,
        "summaries": summaries,
        "metrics": metrics,
        "wall_s": wall,
        "peak_rss_mb": {
            "main": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
            "cases_sum": float(sum(r["peak_rss_mb"] for r in results.values())),
        },
        "cpu_count": os.cpu_count(),
    }
    report.write_json(prov, out / "provenance.json")
    return prov


def _reference_words(opts: Options, info: dict) -> str:
    if opts.reference is not None:
        how = info.get("method")
        return f"{opts.reference} ({'unloaded by ' + how if how else 'as given'})"
    return f"unloaded by {opts.unload}" if opts.unload else "the template geometry (not unloaded)"


def headline(prov: dict) -> dict[str, float]:
    """Relative infarct effects (%) on total work, LV peak pressure, RV and LV work."""
    h, i = prov["summaries"]["healthy"], prov["summaries"]["infarct"]

    def rel(k):
        return 100.0 * (i[k] - h[k]) / h[k]

    return {
        "total_work_pct": rel("total_work_kpa_ml"),
        "lv_peak_pressure_pct": rel("lv_peak_pressure_mmhg"),
        "rv_work_pct": rel("rv_work_kpa_ml"),
        "lv_work_pct": rel("lv_work_kpa_ml"),
        "healthy_lv_ef_pct": h["lv_ef_pct"],
        "healthy_lv_peak_mmhg": h["lv_peak_pressure_mmhg"],
    }


__all__ = ["Options", "headline", "heart_mesh", "prepare", "reproduce", "run_case"]

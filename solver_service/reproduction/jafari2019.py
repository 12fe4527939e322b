"""``reproduce jafari2019``: healthy and acute-infarct hearts beating side by side, Table 3.

Steps (issue 12, ``../shared/docs/physiology.md`` §0, §2.6, §4, §5):

1. the mesh: the ``biventricular`` template at the chosen resolution (coarse by default:
   ``k=4, rows=4``, 108 elements, :data:`RESOLUTIONS`) or ``four-chamber``, idealised or
   ``anatomy="human"`` (the fitted human templates, :mod:`.human_heart`: the four-chamber
   mesh's default anatomy, with its own stop rule); optionally unloaded
   (§4.2 Klotz or §4.3 fixed point, :mod:`solver_service.unloading`) so that the beat's passive
   inflation starts from a zero-pressure reference;
2. the infarct element set grown on it (:mod:`.infarct`, ~15 % of the LV wall volume);
3. two requests (:mod:`.protocol`), identical but for the infarct's contractility 0.1, run in
   parallel on a ``ProcessPoolExecutor`` with 2 workers (one per case: the machine's cores);
   each worker writes its solution document (``DIR/healthy.npz``, ``DIR/infarct.npz``) and
   prints throttled progress lines to stderr;
4. ``DIR/table3.csv|md``, ``DIR/pv_loops.png``, ``DIR/metrics.csv`` and
   ``DIR/provenance.json`` (:mod:`.report`, :mod:`.report_figures`, :mod:`.validation_report`).

The two cases run in :mod:`.jafari_cases`; the provenance's versions and words are
:mod:`.provenance`.
"""

from __future__ import annotations

import os
import resource
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from shared.documents import document_files
from shared.documents.errors import DocumentError
from shared.documents.mesh_document import MeshDocument
from shared.templates import resolution as template_resolution

from . import human_heart as human
from . import report, report_figures, validation_report
from .human_heart import (
    anatomy_of,
    check_anatomy,
    human_heart,
    steady_state_pct_of,
    unloading_check_of,
)
from .infarct import SEEDS, TARGET_FRACTION, grow_infarct, region_of_set
from .jafari_cases import log, run_cases
from .protocol import DT_S, INFARCT_SET, with_element_set, with_fibres
from .provenance import anatomy_words, circulation_words, versions
from .stages import StageClock, process_age_s

CHAMBERS = ("lv", "rv", "la", "ra")  # FE cavities of the reproduction, in R1's names
# The reproduction's resolution names on the one table of template resolutions
# (shared.templates.resolution, where the choice of each mesh is argued): the biventricular
# coarse (the default and --quick, k 4) is the table's "default", its refinement (--convergence)
# "fine" and draft (k 3) "coarse"; the four-chamber coarse is the table's smallest mesh.
LEVEL_OF = {
    "biventricular": {"draft": "coarse", "coarse": "default", "refined": "fine"},
    "four-chamber": {"coarse": "coarse", "refined": "fine"},
}
RESOLUTIONS = {
    name: template_resolution.RESOLUTIONS["biventricular"][level]
    for name, level in LEVEL_OF["biventricular"].items()
}
FOUR_CHAMBER_RESOLUTIONS = {
    name: template_resolution.RESOLUTIONS["four-chamber"][level]
    for name, level in LEVEL_OF["four-chamber"].items()
}
REFINEMENT = {"draft": "coarse", "coarse": "refined"}
GEOMETRIES = template_resolution.GEOMETRIES["biventricular"]
FOUR_CHAMBER_GEOMETRIES = template_resolution.GEOMETRIES["four-chamber"]


def template_options(name: str, resolution: str = "coarse", geometry: str = "ed") -> dict[str, Any]:
    """Template keyword arguments of a mesh name, resolution and geometry (DocumentError if unknown)."""
    if name not in LEVEL_OF:
        raise DocumentError("mesh", f"must be 'biventricular' or 'four-chamber', got {name!r}")
    if resolution not in LEVEL_OF[name]:
        raise DocumentError("resolution", f"must be one of {sorted(LEVEL_OF[name])}, got {resolution!r}")
    return template_resolution.resolution_options(name, LEVEL_OF[name][resolution], geometry)


@dataclass(frozen=True)
class Options:
    """What ``reproduce jafari2019`` runs; see :func:`reproduce`."""

    out: Path
    mesh: str = "four-chamber"  # the paper's heart; "biventricular": the ventricles alone
    # "idealised" | "human" (the fitted human template); None: the mesh's
    # human_heart.DEFAULT_ANATOMY (four-chamber human, biventricular idealised), set on creation
    anatomy: str | None = None
    beats: int = 7
    quick: bool = False
    resolution: str = "coarse"
    geometry: str | None = None  # "unloaded" | "ed" (None: "ed" when unloading, else "unloaded")
    # None | "none" | "klotz" | "fixed-point" (None: the human four-chamber heart's
    # human_heart.HUMAN_FOUR_CHAMBER_UNLOAD, today none, unless geometry or reference is given;
    # unload_of)
    unload: str | None = None
    workers: int = 2
    dt_s: float = DT_S  # protocol.DT_S (its dt_max 2x, relaxed after 0.35 s)
    prerun_beats: int = 10
    # beat.circulation.fit of both cases (none | first-beat | every-beat): first-beat reaches the
    # periodic criterion by beat 4 (README "Reproducing the paper"); none keeps R1's own elastances
    fit: str = "first-beat"
    sigma_scale: float | None = None  # Lumens sigma_act scale (None: protocol.SIGMA_SCALE)
    c_rest: float | None = None  # Lumens diastolic contractility (None: protocol.C_REST, 0)
    circulation: dict[str, Any] | None = None  # R1 overrides (None: protocol.CIRCULATION; {}: R1's own)
    reference: Path | None = None  # a heart-mesh document to run on instead (e.g. an unloaded one)
    convergence: bool = False  # also run the refined mesh (same settings) and compare
    convergence_beats: int = 1  # beats of the refined run (compared beat by beat with the chosen mesh)
    time_limit_min: float | None = None  # wall budget of the chosen mesh's cases (completed beats kept)
    convergence_time_limit_min: float | None = None  # wall budget of the refined cases
    # Klotz and fixed point on the healthy ED state beside the cases (known reference); None: the
    # anatomy's default (human_heart.unloading_check_of: on, but off on the human four-chamber heart)
    unloading_check: bool | None = None
    # the infarct: the mesh's element set of this name (e.g. marked in the add-on) instead of a grown
    # patch; else a patch grown from the seed infarct.SEEDS[infarct_seed] to TARGET_FRACTION
    infarct_set: str | None = None
    infarct_seed: str = "apical-anterior"
    # the periodic steady state that stops each case early (beat.steady_state_ml, mL, and
    # beat.steady_state_pct, %: work and peak pressure too); None: the beat protocol's (EDV < 1 mL),
    # and on the human four-chamber heart HUMAN_FOUR_CHAMBER_STEADY_STATE_PCT (steady_state_pct_of)
    steady_state_ml: float | None = None
    steady_state_pct: float | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    # how the run is shown and stopped, not what it computes (UNRECORDED_OPTIONS: not in the
    # provenance): a bar per case on a terminal, a line per beat in a log (stderr)
    progress: bool = True
    # Ctrl-C (a solver_service.interrupt.StopOnInterrupt): the cases stop between time steps and
    # the tables use the beats both completed, as with a time limit
    interrupt: Any = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "anatomy", anatomy_of(self.mesh, self.anatomy))
        object.__setattr__(self, "unloading_check", unloading_check_of(self))


UNRECORDED_OPTIONS = ("progress", "interrupt")


def heart_mesh(
    name: str, resolution: str = "coarse", geometry: str = "ed", anatomy: str = "idealised"
) -> MeshDocument:
    """The template mesh of the reproduction, with nodal fibres (template rule).

    ``resolution`` and ``geometry`` pick the template options (:func:`template_options`:
    :data:`RESOLUTIONS` / :data:`GEOMETRIES` for the biventricular mesh,
    :data:`FOUR_CHAMBER_RESOLUTIONS` / :data:`FOUR_CHAMBER_GEOMETRIES` for the four-chamber one);
    ``anatomy`` "human" takes the fitted human template (:func:`human_heart`).
    """
    from shared.templates import TEMPLATES

    check_anatomy(name, anatomy, resolution)
    if anatomy == "human":
        return with_fibres(human_heart(geometry, name))
    return with_fibres(TEMPLATES[name](**template_options(name, resolution, geometry)))


def unload_of(opts: Options) -> str | None:
    """The unloading a run does (None: none): ``opts.unload`` ("none": none); else, on the human
    four-chamber heart with no ``geometry`` and no ``reference`` given,
    ``human_heart.HUMAN_FOUR_CHAMBER_UNLOAD`` (its stored size is an end-diastolic shape; today
    None, so the scaled fit); else none."""
    if opts.unload is not None:
        return None if opts.unload == "none" else opts.unload
    if (
        opts.anatomy == "human"
        and opts.mesh == "four-chamber"
        and opts.geometry is None
        and opts.reference is None
    ):
        return human.HUMAN_FOUR_CHAMBER_UNLOAD
    return None


def geometry_of(opts: Options) -> str:
    """The template geometry a run uses: ``opts.geometry``, else "ed" when unloading, else "unloaded"."""
    if opts.geometry is not None:
        return opts.geometry
    return "ed" if unload_of(opts) else "unloaded"


def prepare(opts: Options, resolution: str | None = None) -> tuple[MeshDocument, dict, dict]:
    """The reference mesh (unloaded if asked) with the infarct set, and the unloading report."""
    unload_info: dict = {}
    resolution = resolution or opts.resolution
    if opts.reference is not None:
        from ..unloading.unload import cavity_volumes_ml

        mesh = with_fibres(MeshDocument.from_dict(document_files.load(opts.reference)))
        unload_info = dict(mesh.metadata.get("unloading", {}))
        vols = cavity_volumes_ml(mesh)
        unload_info["volumes_ml"] = {f"{c}_unloaded_ml": vols[c] for c in CHAMBERS if c in vols}
        unload_info["reference"] = str(opts.reference)
    else:
        mesh = heart_mesh(opts.mesh, resolution, geometry_of(opts), anatomy_of(opts.mesh, opts.anatomy))
    unload = unload_of(opts)
    if unload and opts.reference is None:
        from ..unloading.unload import unload_for_reproduction

        mesh, unload_info = unload_for_reproduction(mesh, unload, log=log)
        Path(opts.out).mkdir(parents=True, exist_ok=True)
        document_files.save(mesh.to_dict(), Path(opts.out) / f"unloaded_{unload}_{resolution}.npz")
    elif opts.reference is None and geometry_of(opts) == "unloaded":
        from ..unloading.unload import cavity_volumes_ml

        vols = cavity_volumes_ml(mesh)
        unload_info = {
            "method": "template sized as the zero-pressure reference",
            "volumes_ml": {f"{c}_unloaded_ml": vols[c] for c in CHAMBERS if c in vols},
        }
    region = infarct_region(mesh, opts)
    mesh = with_element_set(mesh, INFARCT_SET, region.elements)
    source = (
        f"element set {opts.infarct_set!r}"
        if opts.infarct_set is not None
        else f"grown from the {opts.infarct_seed} seed"
    )
    return mesh, {**region.to_dict(), "source": source}, unload_info


def infarct_region(mesh: MeshDocument, opts: Options):
    """The infarct of ``opts`` on ``mesh``: its element set ``opts.infarct_set``, measured, or a patch
    grown from the seed ``opts.infarct_seed`` (:data:`~.infarct.SEEDS`); DocumentError if unknown."""
    if opts.infarct_set is not None:
        return region_of_set(mesh, opts.infarct_set)
    if opts.infarct_seed not in SEEDS:
        raise DocumentError("infarct_seed", f"must be one of {sorted(SEEDS)}, got {opts.infarct_seed!r}")
    return grow_infarct(mesh, TARGET_FRACTION, seed=SEEDS[opts.infarct_seed](mesh))


def reproduce(opts: Options) -> dict:
    """Run healthy and infarct, write the outputs, return the provenance dict.

    The wall time of each stage (:mod:`.stages`) goes to ``timings.md`` and the provenance's
    ``stages``."""
    t0 = time.perf_counter()
    clock = StageClock()
    age = process_age_s()
    if age is not None:
        clock.add("start-up: interpreter, imports, arguments", age, "before reproduce()")
    out = Path(opts.out)
    out.mkdir(parents=True, exist_ok=True)
    beats = 1 if opts.quick else opts.beats
    if opts.convergence:
        finer = finer_resolution(opts)  # fail before the chosen mesh's cases run, not after
        if opts.infarct_set is not None:  # the refined template must carry the set too
            anatomy = anatomy_of(opts.mesh, opts.anatomy)
            infarct_region(heart_mesh(opts.mesh, finer, geometry_of(opts), anatomy), opts)
    check_anatomy(opts.mesh, anatomy_of(opts.mesh, opts.anatomy), opts.resolution)
    with clock.stage("mesh: template, derivation, fibres, infarct"):
        mesh, region, unload_info = prepare(opts)
    log(
        f"mesh {opts.mesh} ({anatomy_words(opts)}{opts.resolution}, geometry {geometry_of(opts)}): "
        f"{mesh.n_elements} "
        f"elements; infarct {len(region['elements'])} elements = {100 * region['fraction']:.1f} % of "
        "the LV wall volume"
    )
    checking = opts.unloading_check and opts.reference is None and not unload_of(opts)
    results, sols, check = run_cases(
        mesh,
        opts,
        beats,
        out,
        limit_min=opts.time_limit_min,
        while_running=(lambda req: _unloading_check(mesh, req)) if checking else None,
        clock=clock,
    )
    t_tables = time.perf_counter()
    # both cases compared at the same beat: the last one both completed (a time limit may stop
    # them at different beats)
    n_beats = min(len(s.beat["beats"]) for s in sols.values())
    summaries = {c: report.last_beat_summary(s, n_beats - 1) for c, s in sols.items()}
    per_beat = {c: report.beat_summaries(s)[:n_beats] for c, s in sols.items()}
    periodic = {c: report.periodicity(per_beat[c]) for c in sols}
    unloaded = {k: v for k, v in unload_info.get("volumes_ml", {}).items()}
    rows = report.table_rows(summaries["healthy"], summaries["infarct"], unloaded)
    stopped = n_beats < beats and any(r["outcome"] == "cancelled" for r in results.values())
    sigma = results["healthy"]["sigma_scale"]
    steady = all(p["periodic"] for p in periodic.values())
    change = max(p["max_change_pct"] for p in periodic.values()) if n_beats > 1 else float("nan")
    state_words = (
        " (one beat, not a periodic steady state)"
        if n_beats == 1
        else f", {'periodic' if steady else 'not yet periodic'}: last-beat change of EDV/ESV/work/peak "
        f"up to {change:.1f} %"
    )
    caption = (
        f"Jafari 2019 Table 3, ours vs the paper: {opts.mesh} template ({anatomy_words(opts)}"
        f"{opts.resolution}, "
        f"{mesh.n_elements} elements), last of {n_beats} beat(s) at dt {1e3 * opts.dt_s:g} ms, "
        f"Lumens sigma_scale {sigma:g}, C_rest {results['healthy']['c_rest']:g}, "
        f"R1 overrides {circulation_words(results['healthy']['circulation'])}"
        f"{state_words}"
        f"{f' (stopped by the {opts.time_limit_min:g}-min time limit)' if stopped else ''}; reference "
        f"{_reference_words(opts, unload_info)}; "
        f"infarct {100 * region['fraction']:.1f} % of the LV wall volume ({region['source']})."
    )
    report.write_table(rows, out, caption)
    report.write_beats_csv(per_beat, out / "beats.csv")
    clock.add("tables: Table 3, beats, periodicity", time.perf_counter() - t_tables, "")
    t_figures = time.perf_counter()
    report_figures.write_pv_loops(sols, out / "pv_loops.png", caption[: caption.index(";")], beat=n_beats - 1)
    if all(c in sols["healthy"].beat["chambers"] for c in ("la", "ra")):  # FE atria: their traces
        report_figures.write_atrial_traces(
            sols, out / "atria.png", caption[: caption.index(";")], beat=n_beats - 1
        )
    from .metrics import ed_es_metrics

    clock.add("figures: PV loops, atria (PNG)", time.perf_counter() - t_figures, "")
    with clock.stage("metrics and validation (tables, PNG)"):
        metrics = {c: ed_es_metrics(mesh, s, n_beats - 1) for c, s in sols.items()}
        validation = _validation(mesh, sols, n_beats, out, caption[: caption.index(";")])
        report.write_metrics_csv(metrics, out / "metrics.csv", validation)
    if check is not None and "chambers" in check:
        from ..unloading.klotz import klotz_edpvr

        h = summaries["healthy"]
        for c, r in check["chambers"].items():  # Klotz from the healthy beat's own ED point
            if f"{c}_edv_ml" not in h:  # an atrium: no end-diastolic point (Klotz is a ventricle's law)
                continue
            r["beat_edv_ml"], r["beat_edp_mmhg"] = h[f"{c}_edv_ml"], h[f"{c}_edp_mmhg"]
            r["klotz_beat_ml"] = klotz_edpvr(r["beat_edv_ml"], r["beat_edp_mmhg"]).v0
        report.write_unloading_md(check, out / "unloading.md")
    conv = None
    if opts.convergence:
        with clock.stage("convergence: the refined mesh's cases"):
            conv = _convergence(opts, per_beat, out)
    wall = time.perf_counter() - t0
    peaks = [float(sum(r["peak_rss_mb"] for r in results.values()))]
    if conv is not None:
        peaks.append(float(sum(r["peak_rss_mb"] for r in conv["results"].values())))
    prov = {
        "reproduction": "jafari2019",
        "options": {
            k: (str(v) if isinstance(v, Path) else v)
            for k, v in opts.__dict__.items()
            if k not in UNRECORDED_OPTIONS
        },
        "versions": versions(),
        "mesh": {
            "name": opts.mesh,
            "anatomy": opts.anatomy,
            "resolution": opts.resolution,
            "geometry": geometry_of(opts),
            "unload": unload_of(opts),
            "elements": mesh.n_elements,
            "digest": mesh.digest(),
        },
        # the periodic state that stopped each case (None: the beat protocol's, EDV within 1 mL)
        "stop_rule": {"steady_state_ml": opts.steady_state_ml, "steady_state_pct": steady_state_pct_of(opts)},
        "infarct": region,
        "unloading": unload_info,
        "unloading_check": check,
        "results": results,
        "summaries": summaries,
        "per_beat": per_beat,
        "periodicity": periodic,
        "convergence": conv,
        "beats_compared": n_beats,
        "stopped_by_time_limit": stopped,
        "metrics": metrics,
        "validation_metrics": validation,
        "wall_s": wall,
        "peak_rss_mb": {
            "main": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
            # the two case workers run at the same time: their peaks add (upper bound)
            "cases_sum": max(peaks),
            "together": max(peaks) + resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        },
        "cpu_count": os.cpu_count(),
    }
    with clock.stage("provenance written"):
        prov["stages"] = clock.to_dict()  # the stages up to here (timings.md has this one too)
        report.write_json(prov, out / "provenance.json")
    clock.write(out / "timings.md")
    prov["stages"] = clock.to_dict()
    return prov


def _validation(mesh: MeshDocument, sols: dict, n_beats: int, out: Path, title: str) -> dict:
    """The paper's validation metrics of beat ``n_beats`` of each case (:mod:`.validation_metrics`):
    ``validation.md``, ``metric_histories.csv``, ``validation_metrics.png``; returns case → summary."""
    from .validation_metrics import beat_histories, summary

    hist = {c: beat_histories(mesh, s, n_beats - 1) for c, s in sols.items()}
    validation_report.write_validation(
        hist, out / "validation.md", out / "metric_histories.csv", out / "validation_metrics.png", title
    )
    return {c: summary(h) for c, h in hist.items()}


def _unloading_check(mesh: MeshDocument, request: dict) -> dict:
    """Klotz and fixed point on the reference inflated to the beat's pre-run EDP (known reference).

    Runs in the main process while the case workers beat; the Klotz V0 of the healthy beat's
    own ED point is added once it has run.
    """
    from shared.documents.simulation_request import SimulationRequest

    from ..protocols.beat import _prerun, circulation_parameters
    from ..unloading.unload import unloading_check

    beat = SimulationRequest.from_dict(request).beat
    state, _ = _prerun(
        circulation_parameters(beat), beat["circulation"]["prerun_beats"], beat["cycle_length_s"]
    )
    edp = {c: float(state.pressure(c)) for c in CHAMBERS if c in mesh.cavities}
    from threadpoolctl import threadpool_limits

    from ..mechanics.linear_solver import preload_mumps

    # beside the two case workers on two cores: one BLAS thread, MUMPS's OpenBLAS included (loaded
    # first, or the limit misses it), as run_simulation holds the workers
    preload_mumps()
    try:
        with threadpool_limits(limits=1):
            return unloading_check(mesh, edp, log=log)
    except RuntimeError as exc:  # a failed passive solve is reported, not fatal to the table
        log(f"unloading check failed: {exc}")
        return {"failed": str(exc)}


def finer_resolution(opts: Options) -> str:
    """The resolution ``--convergence`` compares with (RuntimeError, before any solve, if none)."""
    finer = REFINEMENT.get(opts.resolution)
    known = RESOLUTIONS if opts.mesh == "biventricular" else FOUR_CHAMBER_RESOLUTIONS
    if opts.anatomy == "human":  # one stored resolution (HUMAN_RESOLUTIONS)
        known = {}
    if finer is None or finer not in known or opts.reference is not None:
        raise RuntimeError(f"no refinement of {opts.mesh} {opts.resolution} to compare with")
    return finer


def _convergence(opts: Options, per_beat: dict, out: Path) -> dict:
    """The same run on the next finer resolution, compared beat by beat (``convergence.md|csv``)."""
    finer = finer_resolution(opts)
    mesh_f, region_f, _ = prepare(opts, finer)
    n = max(1, min(opts.convergence_beats, min(len(v) for v in per_beat.values())))
    log(
        f"convergence: {opts.mesh} ({finer}): {mesh_f.n_elements} elements, infarct "
        f"{100 * region_f['fraction']:.1f} %, {n} beat(s)"
    )
    try:
        results, sols, _ = run_cases(
            mesh_f, opts, n, out, tag=f"_{finer}", limit_min=opts.convergence_time_limit_min
        )
    except RuntimeError as exc:  # e.g. no refined beat completed within its time limit
        log(f"convergence: {exc}")
        (out / "convergence.md").write_text(f"Mesh convergence not measured: {exc}\n")
        return {"resolution": finer, "elements": mesh_f.n_elements, "failed": str(exc), "results": {}}
    fine = {c: report.beat_summaries(s) for c, s in sols.items()}
    n = min(n, *(len(v) for v in fine.values()))
    rows = report.convergence_rows(per_beat, fine, n)
    report.write_convergence(rows, out, opts.resolution, finer, n, region_f)
    return {
        "resolution": finer,
        "elements": mesh_f.n_elements,
        "infarct": region_f,
        "beat": n,
        "rows": rows,
        "results": results,
    }


def _reference_words(opts: Options, info: dict) -> str:
    if opts.reference is not None:
        how = info.get("method")
        return f"{opts.reference} ({'unloaded by ' + how if how else 'as given'})"
    if unload_of(opts):
        return f"the ED-sized template unloaded by {unload_of(opts)}"
    if geometry_of(opts) == "unloaded":
        vols = ", ".join(f"{k.split('_')[0].upper()} {v:.1f}" for k, v in info.get("volumes_ml", {}).items())
        return f"the template sized as the zero-pressure state ({vols} mL), inflated by the beat"
    return "the ED-sized template geometry (not unloaded)"


__all__ = ["Options", "heart_mesh", "prepare", "reproduce", "unload_of"]

"""The calibration's FE rounds (``reproduce jafari2019 --calibrate paper``): FE run, 0D calibration
on its surrogate (:mod:`.calibrate`), FE confirmation, until the FE healthy row is within the
tolerance on a periodic FE beat (docs/reproduction-metrics.md §2d, §2e)."""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

from .calibrate import (
    FITTED,
    FITTED_SIZE,
    PAPER_INFARCT,
    ROW,
    STRESSED_VOLUME_ML,
    TARGETS,
    _reusable,
    _table_row,
    calibration_stage,
    coarse_models,
    scaled_laws,
)
from .fe_heart import scaled_reference
from .human_heart import steady_state_pct_of
from .space_mapping import SpaceMapping


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def start_of(folder: Path) -> dict:
    """The point a previous calibration in ``folder`` (``calibration.json``) leads to:
    ``{"circulation": R1 overrides, "heart_scale": λ}`` of its last stage's proposal, else of its
    last FE run."""
    last = json.loads((Path(folder) / "calibration.json").read_text())["stages"][-1]
    if "next_circulation" in last:
        return {"circulation": last["next_circulation"], "heart_scale": float(last["next_heart_scale"])}
    return {"circulation": last["circulation"], "heart_scale": float(last.get("heart_scale", 1.0))}


def own_last_beats(sols: dict) -> tuple[dict, dict]:
    """(case → Table-3 row of its own last beat, case → :func:`~.report.periodicity` there).

    The reproduction's tables compare both cases at the last beat both completed; a strict steady
    state (``beat.steady_state_pct``) stops each case at its own periodic beat, which is the one
    the calibration holds to the row."""
    from . import report

    rows, per = {}, {}
    for c, sol in sols.items():
        beats = report.beat_summaries(sol)
        rows[c], per[c] = _table_row(beats[-1]), report.periodicity(beats)
        per[c]["beat"] = len(beats)
    return rows, per


def calibrate_reproduction(
    opts,
    target: str = "paper",
    rounds: int = 4,
    law: str = "klotz",
    fit: str = "size",
    tol_pct: float = 1.0,
    stressed_volume: float | None = None,
    start: dict | None = None,
) -> dict:
    """``reproduce jafari2019 --calibrate paper``: up to ``rounds`` calibrate–confirm rounds after
    the first FE run, stopping once the FE healthy row is within ``tol_pct`` of the goal on all four
    numbers, on a periodic beat where ``opts.steady_state_pct`` is set.

    ``fit`` "size" fits :data:`~.calibrate.FITTED_SIZE` (the mesh scaled for each round,
    :func:`~.fe_heart.scaled_mesh`, ``DIR/roundK_mesh.npz`` given as the run's reference) with the
    stressed volume held at ``stressed_volume`` (mL, default
    :data:`~.calibrate.STRESSED_VOLUME_ML`), "circulation" :data:`~.calibrate.FITTED`. The
    surrogate is the first FE run's (:func:`~.calibrate.coarse_models`, ``law``), kept over the
    rounds; each FE run adds a point to one :class:`~.space_mapping.SpaceMapping`
    (Broyden-updated correction). ``start``: ``{"circulation", "heart_scale"}`` of the first FE
    run (:func:`start_of`; default ``opts.circulation`` at scale 1).

    **Strict periodicity** (``opts.steady_state_pct``, %, with ``opts.beats`` enough beats): each
    FE case stops at its own beat whose EDV, work and peak pressure changed by less than that; the
    row of each case's own last beat is the one fitted (:func:`own_last_beats`), and a run counts
    as done only if its healthy case ended periodic to that criterion (:func:`~.report.periodicity`
    of the row's quantities) as well as within ``tol_pct``. Writes ``DIR/calibration.md|json``
    beside each FE run's reproduction outputs (``DIR/uncalibrated/`` or ``DIR/start/``,
    ``DIR/round1/``, …) and returns the summary dict. An FE run whose folder already holds a
    finished reproduction with the same options is not run again.
    """
    from shared.documents import document_files
    from shared.documents.solution_document import SolutionDocument

    from . import jafari2019
    from .calibration_report import calibration_md
    from .protocol import CIRCULATION

    if target not in TARGETS:
        raise ValueError(f"unknown calibration target {target!r}; known: {', '.join(TARGETS)}")
    fitted = {"size": FITTED_SIZE, "circulation": FITTED}.get(fit)
    if fitted is None:
        raise ValueError(f"unknown calibration fit {fit!r}; known: size, circulation")
    goal = TARGETS[target]
    out = Path(opts.out)
    out.mkdir(parents=True, exist_ok=True)
    strict = steady_state_pct_of(opts)  # the runs' own stop rule (the human heart's by default)
    stages: list[dict] = []
    mapping, coarse = SpaceMapping(), None
    held = STRESSED_VOLUME_ML if stressed_volume is None else float(stressed_volume)
    hold = {"stressed_volume": held} if fit == "size" else None
    if start is None:
        circ, scale = dict(CIRCULATION if opts.circulation is None else opts.circulation), 1.0
        run_opts = replace(opts, out=out / "uncalibrated", circulation=circ)
    else:
        circ, scale = dict(start["circulation"]), float(start.get("heart_scale", 1.0))
        ref = scaled_reference(opts, scale, out / "start_mesh.npz") if fit == "size" else opts.reference
        run_opts = replace(opts, out=out / "start", circulation=circ, reference=ref)
    summary: dict = {}
    for k in range(rounds + 1):
        prov = _reusable(run_opts)
        if prov is None:
            _log(f"calibration: FE run {k} of {rounds} ({run_opts.out}), heart scale {scale:.5g}, "
                 f"R1 overrides {json.dumps(circ)}")  # fmt: skip
            prov = jafari2019.reproduce(run_opts)
        else:
            _log(f"calibration: FE run {k} of {rounds}: reusing the finished run in {run_opts.out}")
        sols = {
            c: SolutionDocument.from_dict(document_files.load(prov["results"][c]["solution"]))
            for c in ("healthy", "infarct")
        }
        fe, per = own_last_beats(sols)
        if coarse is None:
            coarse = coarse_models(sols, circ, law)
            coarse = {c: (p, scaled_laws(laws, 1.0 / scale)) for c, (p, laws) in coarse.items()}
        within = max(abs(100.0 * (fe["healthy"][q] / goal[q] - 1.0)) for q in ROW) < tol_pct
        periodic = strict is None or per["healthy"]["max_change_pct"] < strict
        done = k == rounds or (within and periodic)
        stage, cal = calibration_stage(fe, sols, circ, goal, not done, law, coarse, mapping, fitted, scale,
                                       hold)  # fmt: skip
        stage["run"] = str(run_opts.out)
        stage["periodicity"] = per
        stage["strict_steady_state_pct"] = strict
        stage["periodic"] = periodic
        stages.append(stage)
        summary = {"target": target, "goal": goal, "paper_infarct": PAPER_INFARCT, "fitted": list(fitted),
                   "hold": hold, "tol_pct": tol_pct, "start": start, "steady_state_pct": strict,
                   "stages": stages}  # fmt: skip
        (out / "calibration.json").write_text(json.dumps(summary, indent=1, default=float))  # each stage
        (out / "calibration.md").write_text(calibration_md(summary))
        if cal is None:
            break
        _log(
            "calibration (0D): "
            + ", ".join(f"{n} {v:.4g}" for n, v in cal.values.items())
            + f"; residuals {max(abs(r) for r in cal.residuals_pct.values()):.1e} %; {cal.message}"
        )
        if not cal.success:
            break
        circ, scale = stage["next_circulation"], float(stage["next_heart_scale"])
        ref = scaled_reference(opts, scale, out / f"round{k + 1}_mesh.npz")
        run_opts = replace(opts, out=out / f"round{k + 1}", circulation=circ, reference=ref)
    return summary


__all__ = ["calibrate_reproduction", "own_last_beats", "start_of"]

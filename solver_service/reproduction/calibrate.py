"""Calibration to the paper's healthy row (``reproduce jafari2019 --calibrate paper``).

The paper's Table 3 healthy row fixes four numbers: LV and RV work (557, 345 kPa·mL), the LV
peak pressure (11.04 kPa) and the lowest (minimum systemic arterial) pressure (5.58 kPa). Four
quantities are fitted, one per number it mostly sets (docs/reproduction-metrics.md §2, §2d):
``r_sys`` (mmHg·s/mL, the mean arterial pressure), ``c_sa`` (mL/mmHg, the pulse pressure, peak
vs minimum), ``r_pul`` (mmHg·s/mL, the RV's afterload) and either the ``stressed_volume`` (mL,
the preload: :data:`FITTED`) or the heart's linear scale ``heart_scale`` (:data:`FITTED_SIZE`,
the default): the row gives no volumes, and the draft FE heart's steep EDPVR caps its EDV near
82 mL whatever the preload, so its stroke work at the paper's pressures is short unless the heart
is larger. C_SV, C_PV and the ventricles' strength are not fitted: the row does not determine
them (``../shared/docs/jafari-identifiability.md``); they are the envelope's axes.

The fit loop is 0D: each FE case is replaced by its surrogate (:func:`~.fe_heart.fe_heart`,
fitted chamber laws), run to its periodic beat by compiled RK4
(:func:`~.calibrate_periodic.anderson_periodic_beat`), and the four parameters are found
by Levenberg–Marquardt (``scipy.optimize.least_squares``) on their logarithms. The surrogate's
error against each FE run is corrected by space mapping with a Broyden-updated correction
(:mod:`.space_mapping`), and each calibrated point is run on the FE heart
(:func:`.calibrate_runs.calibrate_reproduction`) until its healthy row is within 1 %. The infarct row is
predicted by the infarct surrogate under the calibrated circulation, times its own FE ratios.
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..circulation.chamber_law import ChamberLaw
from ..circulation.metrics import loop_work
from ..circulation.parameters import R1Parameters
from ..circulation.surrogate import stable_dt
from .calibrate_periodic import anderson_periodic_beat
from .fe_heart import fe_heart, fe_surrogate, scaled_laws
from .paper_rows import MMHG_TO_KPA, PAPER_EFFECTS, PAPER_HEALTHY, PAPER_INFARCT, ROW
from .space_mapping import SpaceMapping

TARGETS = {"paper": PAPER_HEALTHY}
FITTED = ("r_sys", "c_sa", "stressed_volume", "r_pul")
# the heart's size in place of the stressed volume (``--calibrate-fit size``, reproduction-metrics.md
# §2d): "heart_scale" is the linear scale λ of the FE mesh against the template, its chambers'
# volumes ×λ³ at the same pressures (ChamberLaw.scaled); the stressed volume is held
FITTED_SIZE = ("r_sys", "c_sa", "heart_scale", "r_pul")
# the stressed volume held by the size fit (mL): with the draft FE heart's surrogate the row is
# reached with LV EDP 14 mmHg, mean LA 10 and RA 6 mmHg (normal adult ranges); at R1's 1270 mL no
# scale reaches it (the filling is too low), at 2000 mL the LV EDP is 27 mmHg (§2d)
STRESSED_VOLUME_ML = 1600.0
_COMPARTMENTS = ("la", "lv", "sa", "sv", "ra", "rv", "pa", "pv")


def unstressed_volume(params: R1Parameters) -> float:
    """Sum of the eight compartments' unstressed volumes v0 (mL)."""
    return float(sum(getattr(params, c).v0 for c in _COMPARTMENTS))


def fitted_values(params: R1Parameters) -> dict[str, float]:
    """The four fitted quantities of a circulation (:data:`FITTED`)."""
    return {
        "r_sys": params.resistances.sys,
        "c_sa": params.sa.compliance,
        "stressed_volume": params.total_volume - unstressed_volume(params),
        "r_pul": params.resistances.pul,
    }


def with_fitted(params: R1Parameters, values: dict[str, float]) -> R1Parameters:
    """``params`` with the four :data:`FITTED` quantities set (the total volume from the stressed one)."""
    v = {**fitted_values(params), **values}
    return replace(
        params,
        resistances=replace(params.resistances, sys=float(v["r_sys"]), pul=float(v["r_pul"])),
        sa=replace(params.sa, compliance=float(v["c_sa"])),
        total_volume=float(v["stressed_volume"]) + unstressed_volume(params),
    )


def overrides(params: R1Parameters, base: dict[str, Any] | None = None) -> dict[str, Any]:
    """R1 overrides (``beat.circulation.parameters``) of ``base`` with ``params``' fitted quantities."""
    base = json.loads(json.dumps(base or {}))
    base.setdefault("resistances", {}).update(sys=params.resistances.sys, pul=params.resistances.pul)
    base.setdefault("sa", {})["compliance"] = params.sa.compliance
    base["total_volume"] = params.total_volume
    return base


def row_of_beat(volumes: NDArray[np.float64], pressures: NDArray[np.float64]) -> dict[str, float]:
    """Table-3 quantities of one 0D beat ((n + 1, 8) volumes in mL and pressures in mmHg)."""
    lv, rv, sa = (_COMPARTMENTS.index(c) for c in ("lv", "rv", "sa"))
    out = {
        "lv_work_kpa_ml": MMHG_TO_KPA * loop_work(volumes[:, lv], pressures[:, lv]),
        "rv_work_kpa_ml": MMHG_TO_KPA * loop_work(volumes[:, rv], pressures[:, rv]),
        "lv_peak_pressure_mmhg": float(pressures[:, lv].max()),
        "min_aortic_pressure_mmhg": float(pressures[:, sa].min()),
    }
    for c, k in (("lv", lv), ("rv", rv)):
        edv, esv = float(volumes[:, k].max()), float(volumes[:, k].min())
        out.update({f"{c}_edv_ml": edv, f"{c}_esv_ml": esv, f"{c}_ef_pct": 100.0 * (edv - esv) / edv})
    out["total_work_kpa_ml"] = out["lv_work_kpa_ml"] + out["rv_work_kpa_ml"]
    return out


def periodic_row(
    params: R1Parameters, volumes0=None, tol_ml: float = 1e-9, laws: dict[str, ChamberLaw] | None = None
) -> tuple[dict, NDArray]:
    """(:func:`row_of_beat` of the periodic beat, its end volumes (8,)) of a 0D circulation
    (``laws``: fitted chamber laws replacing R1's, :mod:`~solver_service.circulation.chamber_law`).

    RK4 at Δt 1 ms, shorter with fitted laws where their exponential EDPVR is stiff
    (:func:`~solver_service.circulation.surrogate.stable_dt`); the periodic state by
    Anderson-accelerated shooting (:func:`~.calibrate_periodic.anderson_periodic_beat`: the plain
    iteration's criterion, ~15 beats from R1's initial state where plain iteration took 160–330)."""
    dt = stable_dt(params, laws)
    vol, pres, _ = anderson_periodic_beat(params, volumes0, tol_ml=tol_ml, max_beats=2000, dt=dt, laws=laws)
    return row_of_beat(vol, pres), vol[-1]


@dataclass(frozen=True)
class Calibration:
    """A 0D calibration: the fitted quantities, the row they give and its residuals.

    ``residuals_pct``: 100·(ours − target)/target per :data:`ROW` entry; ``condition``: the
    condition number of the log-log sensitivity matrix ∂log(row)/∂log(x) at the solution (how
    much a relative error in the row can be amplified in the parameters).
    """

    values: dict[str, float]
    row: dict[str, float]
    target: dict[str, float]
    residuals_pct: dict[str, float]
    success: bool
    evaluations: int
    condition: float
    message: str = ""
    volumes: list[float] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def calibrate(
    params: R1Parameters,
    target: dict[str, float] | None = None,
    start: dict[str, float] | None = None,
    tol: float = 1e-10,
    max_evaluations: int = 400,
    laws: dict[str, ChamberLaw] | None = None,
    shift=None,
    fitted: tuple[str, ...] = FITTED,
) -> Calibration:
    """Fit the :data:`FITTED` quantities of ``params`` so that its periodic beat gives ``target``.

    ``params`` is a 0D heart (e.g. :func:`fe_surrogate`); ``start`` the first guess (default the
    values of ``params``). Levenberg–Marquardt on log(x) with forward-difference Jacobians (step
    1e-5 relative: the periodic beat is converged to 1e-9 mL, so each residual carries ~1e-11 of
    noise, well below the step's truncation error ~1e-5·|f''|). ``success`` is False, with the
    residuals reported, when the solver stops above 1e-6 relative (or after ``max_evaluations``
    residual evaluations; the fits in the tests take ~170, a few seconds).

    ``laws``: fitted chamber laws of the 0D heart (:func:`periodic_row`). ``shift``: a
    space-mapping correction z ↦ (4,) added to log(row) (:class:`~.space_mapping.Correction`, z
    the log of the :data:`FITTED` values): the corrected surrogate is fitted, and its residuals
    are reported. ``fitted``: :data:`FITTED` or :data:`FITTED_SIZE` (``laws`` then being the
    heart's at scale 1, :func:`scaled_laws`).
    """
    from scipy.optimize import least_squares

    target = dict(PAPER_HEALTHY if target is None else target)
    x0 = {**fitted_values(params), "heart_scale": 1.0, **(start or {})}
    names = tuple(fitted)
    state: dict[str, Any] = {"v": None, "n": 0}

    def evaluate(z):
        x = dict(zip(names, np.exp(z), strict=True))
        p = with_fitted(params, x)
        v0 = state["v"]
        if v0 is not None:  # warm start; the systemic veins take the total-volume change
            v0 = v0.copy()
            v0[_COMPARTMENTS.index("sv")] += p.total_volume - v0.sum()
        row, v = periodic_row(p, v0, laws=scaled_laws(laws, x.get("heart_scale", 1.0)))
        state["v"], state["n"] = v, state["n"] + 1
        return row

    def offset(z):
        return np.zeros(len(ROW)) if shift is None else np.asarray(shift(np.asarray(z)), dtype=float)

    best = {"z": None, "norm": math.inf}

    def residual(z):
        if state["n"] >= max_evaluations:
            raise _Budget
        try:
            row = evaluate(z)  # one periodic beat per trial point
            r = np.array([math.log(row[k] / target[k]) for k in ROW]) + offset(z)
        except (RuntimeError, FloatingPointError, ValueError):
            # no periodic beat at this trial point (e.g. a chamber overfilled past its fitted EDPVR):
            # a residual far above any reached one makes Levenberg–Marquardt shorten its step
            state["v"], state["n"] = None, state["n"] + 1
            return np.full(len(ROW), 10.0)
        if np.linalg.norm(r) < best["norm"]:
            best["z"], best["norm"] = np.array(z), float(np.linalg.norm(r))
        return r

    z0 = np.log([x0[k] for k in names])
    cond = float("nan")
    try:
        sol = least_squares(residual, z0, method="lm", diff_step=1e-5, xtol=tol, ftol=tol, gtol=tol)
        z, msg = sol.x, str(sol.message)
        cond = float(np.linalg.cond(sol.jac))
    except _Budget:
        z, msg = best["z"], f"stopped after {max_evaluations} evaluations (best point kept)"
    except (RuntimeError, FloatingPointError, ValueError) as exc:  # no periodic beat on the way
        z, msg = (z0 if best["z"] is None else best["z"]), f"failed: {exc} (best point kept)"
    try:
        row = evaluate(z)
    except (RuntimeError, FloatingPointError, ValueError) as exc:  # the best point has no periodic beat
        state["v"] = None
        row = {k: math.nan for k in ROW}
        msg = f"{msg}; no periodic beat at the point kept ({exc})"
    corrected = {k: row[k] * math.exp(o) for k, o in zip(ROW, offset(z), strict=True)}
    res = {k: 100.0 * (corrected[k] - target[k]) / target[k] for k in ROW}
    return Calibration(
        values=dict(zip(names, (float(x) for x in np.exp(z)), strict=True)),
        row=row,
        target=target,
        residuals_pct=res,
        success=max(abs(r) for r in res.values()) < 1e-4,
        evaluations=state["n"],
        condition=cond,
        message=msg,
        volumes=[] if state["v"] is None else [float(x) for x in state["v"]],
    )


class _Budget(Exception):
    """The calibration's evaluation budget is spent."""


def effects(healthy: dict[str, float], infarct: dict[str, float]) -> dict[str, float]:
    """Relative infarct effects (%) on total work, LV peak pressure, RV work, LV work, lowest pressure."""

    def rel(k):
        return 100.0 * (infarct[k] - healthy[k]) / healthy[k]

    return {
        "total_work_pct": rel("total_work_kpa_ml"),
        "lv_peak_pressure_pct": rel("lv_peak_pressure_mmhg"),
        "rv_work_pct": rel("rv_work_kpa_ml"),
        "lv_work_pct": rel("lv_work_kpa_ml"),
        "min_aortic_pressure_pct": rel("min_aortic_pressure_mmhg"),
    }


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def coarse_models(solutions: dict, circulation: dict, law: str = "klotz") -> dict[str, tuple]:
    """case → (R1 parameters, fitted chamber laws or None): the 0D surrogate of each FE case.

    ``law`` "klotz": :func:`~.fe_heart.fe_heart` (exponential EDPVR, ESPVR with its own
    intercept: holds across loads); "elastance": :func:`fe_surrogate` (R1's law, the beat
    protocol's fitting rule)."""
    if law == "klotz":
        hearts = {c: fe_heart(solutions[c], circulation) for c in solutions}
        return {c: (h.params, h.laws) for c, h in hearts.items()}
    if law == "elastance":
        return {c: (fe_surrogate(solutions[c], circulation), None) for c in solutions}
    raise ValueError(f"surrogate law {law!r}: known 'klotz', 'elastance'")


def _log_row(row: dict[str, float]) -> NDArray[np.float64]:
    return np.log([row[k] for k in ROW])


def calibration_stage(
    fe: dict[str, dict],
    solutions: dict,
    circulation: dict,
    goal: dict[str, float],
    recalibrate: bool = True,
    law: str = "klotz",
    coarse: dict[str, tuple] | None = None,
    mapping: SpaceMapping | None = None,
    fitted: tuple[str, ...] = FITTED,
    heart_scale: float = 1.0,
    hold: dict[str, float] | None = None,
) -> tuple[dict, Calibration | None]:
    """One FE run's part of the calibration: the surrogates' error against its FE rows, and
    (``recalibrate``) the next circulation by space mapping and its infarct prediction.

    ``fe``: case → Table-3 row of the FE run (``healthy``, ``infarct``); ``solutions``: case → its
    solution document; ``circulation``: the R1 overrides the run used; ``heart_scale``: the
    linear scale of its mesh against the template. ``coarse``: the surrogate kept over the rounds
    (:func:`coarse_models` of the first FE run, at scale 1; default this run's own), evaluated
    under this run's circulation and scale; ``mapping``: the :class:`~.space_mapping.SpaceMapping`
    carried over the rounds (each FE run adds its point: its correction's Broyden update is what
    makes the rounds converge); ``fitted``: :data:`FITTED` or :data:`FITTED_SIZE`; ``hold``:
    unfitted quantities set for the next circulation (e.g. the stressed volume with
    :data:`FITTED_SIZE`). Returns (the stage's record, the calibration or None).
    """
    own = coarse_models(solutions, circulation, law)
    own = {c: (p, scaled_laws(laws, 1.0 / heart_scale)) for c, (p, laws) in own.items()}
    coarse = coarse or own
    x = {**fitted_values(R1Parameters.from_dict(circulation, path="circulation")), "heart_scale": heart_scale}
    here = {c: (with_fitted(p, x), scaled_laws(laws, heart_scale)) for c, (p, laws) in coarse.items()}
    rows = {c: periodic_row(p, laws=laws)[0] for c, (p, laws) in here.items()}
    own_rows = {c: periodic_row(with_fitted(p, x), laws=scaled_laws(laws, heart_scale))[0]
                for c, (p, laws) in own.items()}  # fmt: skip

    def vs_fe(r):
        return {c: {k: 100.0 * (r[c][k] / fe[c][k] - 1.0) for k in ROW} for c in r}

    stage: dict[str, Any] = {
        "circulation": circulation,
        "heart_scale": heart_scale,
        "fitted": list(fitted),
        "fe": fe,
        "fe_effects": effects(fe["healthy"], fe["infarct"]),
        "fe_residuals_pct": {k: 100.0 * (fe["healthy"][k] - goal[k]) / goal[k] for k in ROW},
        "surrogate_law": law,
        "surrogate": {c: _laws(p, laws) for c, (p, laws) in here.items()},
        "surrogate_rows": rows,
        "surrogate_vs_fe_pct": vs_fe(rows),
        "own_fit_vs_fe_pct": vs_fe(own_rows),
    }
    if not recalibrate:
        return stage, None
    mapping = SpaceMapping() if mapping is None else mapping
    z = np.log([x[n] for n in fitted])
    corr = mapping.add(z, _log_row(fe["healthy"]), _log_row(rows["healthy"]))
    x_next = {**x, **(hold or {})}
    p_h, laws_h = coarse["healthy"]
    cal = calibrate(with_fitted(p_h, x_next), goal, start=x_next, laws=laws_h, shift=corr, fitted=fitted)
    p_i, laws_i = coarse["infarct"]
    scale = cal.values.get("heart_scale", heart_scale)
    x_next.update(cal.values)
    pred0 = periodic_row(with_fitted(p_i, x_next), laws=scaled_laws(laws_i, scale))[0]
    pred = {k: pred0[k] * fe["infarct"][k] / rows["infarct"][k] for k in ROW}
    pred["total_work_kpa_ml"] = pred["lv_work_kpa_ml"] + pred["rv_work_kpa_ml"]
    healthy_goal = {**goal, "total_work_kpa_ml": goal["lv_work_kpa_ml"] + goal["rv_work_kpa_ml"]}
    stage.update(
        correction=corr.to_dict(),
        calibration=cal.to_dict(),
        predicted_infarct_0d=pred0,
        predicted_infarct=pred,
        predicted_effects=effects(healthy_goal, pred),
        next_circulation=overrides(with_fitted(R1Parameters.from_dict(circulation), x_next), circulation),
        next_heart_scale=scale,
    )
    return stage, cal


def _reusable(run_opts) -> dict | None:
    """The provenance of a finished reproduction in ``run_opts.out`` run with the same options
    (an interrupted calibration goes on from its last complete FE run), else None."""
    path = Path(run_opts.out) / "provenance.json"
    try:
        prov = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    from .jafari2019 import UNRECORDED_OPTIONS

    same = {
        k: (str(v) if isinstance(v, Path) else v)
        for k, v in run_opts.__dict__.items()
        if k not in UNRECORDED_OPTIONS  # how the run is shown and stopped: not in the provenance
    }
    if json.loads(json.dumps(same)) != prov.get("options") or "summaries" not in prov:
        return None
    if not all(Path(prov["results"][c]["solution"]).exists() for c in ("healthy", "infarct")):
        return None
    return prov


def _table_row(s: dict) -> dict[str, float]:
    keys = (*ROW, "total_work_kpa_ml", "lv_edv_ml", "lv_esv_ml", "lv_ef_pct", "rv_edv_ml", "rv_esv_ml")
    return {k: float(s[k]) for k in keys if k in s}


def _laws(p: R1Parameters, laws: dict[str, ChamberLaw] | None = None) -> dict[str, dict[str, float]]:
    out = {c: {k: getattr(getattr(p, c), k) for k in ("emin", "eact", "v0")} for c in ("lv", "rv")}
    return {**out, **{c: law.to_dict() for c, law in (laws or {}).items()}}


__all__ = [
    "FITTED",
    "FITTED_SIZE",
    "PAPER_EFFECTS",
    "PAPER_HEALTHY",
    "PAPER_INFARCT",
    "ROW",
    "Calibration",
    "calibrate",
    "calibration_stage",
    "coarse_models",
    "effects",
    "fe_surrogate",
    "fitted_values",
    "overrides",
    "periodic_row",
    "row_of_beat",
    "scaled_laws",
    "with_fitted",
]

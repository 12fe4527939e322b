"""Regional analysis of a beat: strains relative to end-diastole, thickening and work per region.

numpy and this package only, so the Blender add-on runs the same analysis as the solver.

The kernels are :mod:`.strain` (frames, strains, thickening) and :mod:`.segments`
(the LV axis, AHA segments, infarct / border zone / remote); this module applies them to a beat
solution document at the solver's Gauss points (``solution.gauss_order``, 4 when the solution has
no Gauss fields) and averages per region, weighted by the ED volume of each point
(``det J_ED`` × Gauss weight).

* **Beat and instants**: one completed beat (default the last, ``beat.beats``); ED is the state
  nearest the mitral valve closure before the beat's aortic opening, ES the state nearest the
  aortic closure (:func:`.cycle_events.instants`; Voigt et al. 2015), with a volume rule for runs without
  those valves.
* **Curves**: the region mean of each strain at every state of the beat (ED gives 0).
* **Peaks**: the most negative mean (circumferential, longitudinal, fibre) or the largest
  (radial, thickening) from ED to the end of the beat, and its time after ED (s).
* **Regional work** (kPa = kJ/m³): the area of the region's mean fibre stress – fibre strain
  loop, ``W = −∮ σ̄_f dε̄_f`` over the beat (closed by the straight line from the last state to
  the first), σ̄_f the mean Cauchy fibre stress f·σ·f (the solution's ``fibre_stress`` Gauss field, kPa) and
  ε̄_f the mean natural fibre strain ln λ_f. For an incompressible wall σ_f dε_f is the work
  per unit volume of a fibre under uniaxial stress; the loop area is the fibre stress–strain
  area of Delhaas et al. 1994 (*Regional fiber stress-fiber strain area as an estimate of
  regional blood flow and oxygen demand in the canine heart*, J Appl Physiol 77:1040-1046), the
  regional analogue of the PV-loop work. Counter-clockwise loops (shortening under load) are
  positive.

The reference fibres come as a function of the points (:func:`analyse_states`); the solver
side (``solver_service/regional.py``) builds it from a request's fibre rule. Without fibres there
is no fibre strain and no work.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..documents.errors import DocumentError
from ..documents.mesh_document import MeshDocument
from ..documents.solution_document import SolutionDocument
from ..numerics.geometry import at_reference_points
from ..numerics.quadrature import Quadrature, gauss_tensor
from .segments import SEGMENT_NAMES, aha_segments, element_regions, lv_axis, lv_elements
from .strain import (
    cardiac_frames,
    engineering,
    green_lagrange,
    push_forward,
    relative_deformation,
    stretches,
    thickening,
    transmural_coordinates,
)

FloatArray = NDArray[np.float64]
# engineering strains (dimensionless) per Gauss point; the sign a peak takes
QUANTITIES = {
    "circumferential": ("circumferential strain", -1),
    "longitudinal": ("longitudinal strain", -1),
    "radial": ("radial strain", 1),
    "thickening": ("wall thickening", 1),
    "fibre": ("fibre strain", -1),
}


@dataclass(frozen=True)
class RegionalAnalysis:
    """Region means of one beat.

    ``time`` (S,) s of the beat's states; ``i_ed``/``i_es`` indices into it; ``regions`` the keys
    (``"1"``..``"17"``, ``LV``, ``RV``, ``LA``, ``RA``, ``infarct``, ``border_zone``, ``remote``)
    and ``labels`` their names; ``volume_ml`` (R,) ED wall volume; ``curves`` {quantity: (S, R)}
    engineering strains; ``es_green_lagrange`` {quantity: (R,)} Green–Lagrange strains at ES;
    ``fibre_stress`` (S, R) kPa and ``work_kpa`` (R,) kJ/m³ (NaN without fibres or stress);
    ``segment`` (E, q) AHA segment of each Gauss point (0: not LV).
    """

    time: FloatArray
    i_ed: int
    i_es: int
    regions: list[str]
    labels: list[str]
    volume_ml: FloatArray
    curves: dict[str, FloatArray]
    es_green_lagrange: dict[str, FloatArray]
    fibre_stress: FloatArray | None
    work_kpa: FloatArray
    segment: NDArray[np.int64]
    beat: int
    notes: list[str] = field(default_factory=list)
    events: dict[str, float] = field(default_factory=dict)

    @property
    def t_ed(self) -> float:
        return float(self.time[self.i_ed])

    @property
    def t_es(self) -> float:
        return float(self.time[self.i_es])

    def peak(self, quantity: str) -> tuple[FloatArray, FloatArray]:
        """(value, time after ED in s) of each region's peak of ``quantity`` over the beat."""
        c = self.curves[quantity][self.i_ed :]  # from ED on
        sign = QUANTITIES[quantity][1]
        k = np.argmax(sign * np.nan_to_num(c, nan=-np.inf * sign), axis=0)
        r = np.arange(c.shape[1])
        return c[k, r], self.time[self.i_ed + k] - self.t_ed

    def rows(self) -> list[dict[str, Any]]:
        """One dict per region: the ``segments.csv`` columns (strains in %, times in s)."""
        out = []
        for j, (key, label) in enumerate(zip(self.regions, self.labels, strict=True)):
            row: dict[str, Any] = {"segment": key, "name": label, "ed_volume_ml": self.volume_ml[j]}
            for q in self.curves:
                row[f"es_{q}_pct"] = 100 * self.curves[q][self.i_es, j]
            for q in self.es_green_lagrange:
                row[f"es_{q}_green_lagrange_pct"] = 100 * self.es_green_lagrange[q][j]
            for q in self.curves:
                v, t = self.peak(q)
                row[f"peak_{q}_pct"] = 100 * v[j]
                row[f"time_to_peak_{q}_s"] = t[j]
            row["work_kpa"] = self.work_kpa[j]
            out.append(row)
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: instants, the table rows and the curves (NaN as null)."""

        def clean(v):
            if isinstance(v, (float, np.floating)):
                return None if not np.isfinite(v) else float(v)
            return v

        return {
            "beat": self.beat,
            "t_ed_s": self.t_ed,
            "t_es_s": self.t_es,
            "valve_events_s": dict(self.events),
            "units": {
                "strain": "% (engineering, relative to ED)",
                "work": "kPa (kJ/m^3)",
                "time": "s",
                "volume": "mL",
                "fibre_stress": "kPa",
            },
            "segments": [{k: clean(v) for k, v in r.items()} for r in self.rows()],
            "time_s": self.time.tolist(),
            "curves_pct": {
                q: {key: [clean(100 * v) for v in c[:, j]] for j, key in enumerate(self.regions)}
                for q, c in self.curves.items()
            },
            "notes": list(self.notes),
        }


def beat_window(solution: SolutionDocument, beat: int = -1) -> tuple[NDArray[np.int64], int]:
    """State indices of one completed beat and its number (1-based)."""
    if solution.beat is None or solution.time is None:
        raise DocumentError("beat", "regional analysis needs a beat solution (protocol: beat)")
    beats = solution.beat.get("beats") or []
    if not beats:
        raise DocumentError("beat.beats", "the run completed no beat")
    if not -len(beats) <= beat < len(beats):
        raise DocumentError("beat", f"beat {beat} out of range: the run completed {len(beats)}")
    b = beats[beat]
    t = np.asarray(solution.time)
    sel = np.flatnonzero((t >= b["t_start"] - 1e-9) & (t <= b["t_end"] + 1e-9))
    if sel.size < 3:
        raise DocumentError("time", f"beat {beat} has {sel.size} stored states; need at least 3")
    return sel, int(b.get("beat", beat % len(beats) + 1))


def region_weights(
    mesh: MeshDocument, segment: NDArray[np.int64], dV: FloatArray
) -> tuple[list[str], list[str], FloatArray]:
    """Keys, labels and normalised weights (R, E·q) of every non-empty region."""
    keys, labels, masks = [], [], []
    for k in range(1, 18):
        keys.append(str(k))
        labels.append(SEGMENT_NAMES[k - 1])
        masks.append(segment == k)
    E, q = segment.shape
    for name, els in element_regions(mesh).items():
        m = np.zeros((E, q), dtype=bool)
        m[els] = True
        keys.append(name)
        labels.append(name.replace("_", " "))
        masks.append(m)
    W = np.stack([(m * dV).reshape(-1) for m in masks])
    return keys, labels, W


def midpoint_rule(n: int) -> Quadrature:
    """Centres of n³ equal sub-cells of the unit cube (ξ₁ fastest), weights 1/n³."""
    c = (np.arange(n) + 0.5) / n
    g3, g2, g1 = np.meshgrid(c, c, c, indexing="ij")
    pts = np.stack([g1.reshape(-1), g2.reshape(-1), g3.reshape(-1)], axis=1)
    return Quadrature(points=pts, weights=np.full(n**3, 1.0 / n**3))


def analyse_states(
    mesh: MeshDocument,
    states: FloatArray,
    time: FloatArray,
    i_ed: int,
    i_es: int,
    *,
    fibres: Callable[[FloatArray, FloatArray], FloatArray | None] | None = None,
    order: int = 4,
    fibre_stress: FloatArray | None = None,
    stress_index: NDArray[np.int64] | None = None,
    subcells: int | None = None,
    beat: int = 0,
    events: dict[str, float] | None = None,
) -> RegionalAnalysis:
    """The analysis of given states (S, P, 3) at ``time`` (S,) with ED and ES indices, at the
    ``order``³ Gauss points of each element or (``subcells`` n) the centres of n³ sub-cells.

    ``fibres(xi (q, 3), X (E, q, 3))`` gives the reference fibre f₀ (E, q, 3) at the points, or
    None (no fibres: no fibre strain, no work); None here means no fibres.
    ``fibre_stress`` (S_all, E, order³) kPa, the values at the Gauss points, at ``stress_index``
    (S,) of it gives the work (interpolated to sub-cell centres).
    """
    quad = gauss_tensor(order) if subcells is None else midpoint_rule(subcells)
    X0 = mesh.element_values()
    pos0, J0 = at_reference_points(X0, quad.points)  # (E, q, 3), (E, q, 3, 3)
    J = np.stack([at_reference_points(mesh.element_values(p), quad.points)[1] for p in states])
    J_ed = J[i_ed]
    axis = lv_axis(mesh)
    segment = np.zeros(pos0.shape[:2], dtype=np.int64)
    lv = lv_elements(mesh)
    segment[lv] = aha_segments(pos0[lv], axis)
    frames = cardiac_frames(J_ed, transmural_coordinates(mesh), lv_axis(mesh, states[i_ed]).axis)
    F = relative_deformation(J, J_ed)  # (S, E, q, 3, 3)
    lam = stretches(F, frames)  # (S, E, q, 3): c, l, r
    per = {
        "circumferential": lam[..., 0],
        "longitudinal": lam[..., 1],
        "radial": lam[..., 2],
    }
    notes = []
    f0 = None if fibres is None else fibres(quad.points, pos0)
    lam_f = None
    if f0 is not None:
        f_ed = push_forward(relative_deformation(J_ed, J0), f0)
        lam_f = np.linalg.norm(np.einsum("seqij,eqj->seqi", F, f_ed), axis=-1)
        per["fibre"] = lam_f
    else:
        notes.append("no fibres (request rule none, mesh without nodal frames): no fibre strain, no work")
    dV = np.linalg.det(J_ed) * quad.weights  # (E, q) mm^3 at ED
    keys, labels, W = region_weights(mesh, segment, dV)
    vol = W.sum(axis=1)
    Wn = W / np.where(vol > 0, vol, np.nan)[:, None]

    def mean(a: FloatArray) -> FloatArray:  # (k, E, q) -> (k, R)
        return a.reshape(a.shape[0], -1) @ Wn.T

    curves = {q: mean(engineering(lam_q)) for q, lam_q in per.items()}
    curves["thickening"] = mean(thickening(F, frames[..., 2]))
    curves = {q: curves[q] for q in QUANTITIES if q in curves}
    es_gl = {q: mean(green_lagrange(lam_q[i_es : i_es + 1]))[0] for q, lam_q in per.items()}
    work = np.full(len(keys), np.nan)
    sigma = None
    if lam_f is not None and fibre_stress is not None:
        idx = np.arange(J.shape[0]) if stress_index is None else np.asarray(stress_index)
        fs = np.asarray(fibre_stress)[idx]
        if subcells is not None:
            from ..numerics.gauss_fields import evaluate

            E, q = dV.shape
            fs = evaluate(fs, order, np.repeat(np.arange(E), q), np.tile(quad.points, (E, 1)))
            fs = fs.reshape(fs.shape[0], E, q)
        sigma = mean(fs)  # (S, R) kPa
        eps = mean(np.log(lam_f))
        s_next, e_next = np.roll(sigma, -1, axis=0), np.roll(eps, -1, axis=0)
        work = -np.sum(0.5 * (sigma + s_next) * (e_next - eps), axis=0)
    elif lam_f is not None:
        notes.append("the solution has no fibre_stress Gauss field: no regional work")
    return RegionalAnalysis(
        time=np.asarray(time, dtype=float),
        i_ed=int(i_ed),
        i_es=int(i_es),
        regions=keys,
        labels=labels,
        volume_ml=vol / 1000.0,
        curves=curves,
        es_green_lagrange=es_gl,
        fibre_stress=sigma,
        work_kpa=work,
        segment=segment,
        beat=beat,
        notes=notes,
        events=dict(events or {}),
    )

"""The paper's own validation metrics (Jafari 2019 §3.1, Fig. 4–5) over a beat's cycle.

Jafari et al. validated their healthy heart against cine MRI (Kaggle data): the normalised
apex–base and atrium–apex distances over the cycle (RMS difference 1.5 % and 1.7 %), the RV basal
dimension ratio ED/ES (theirs 1.62) and, for the infarct, the histories of the LV–septum and
RV–septum distances (Fig. 5b). The Kaggle curves are not available to us, so ours are set
beside published normal-adult values (``docs/reproduction-metrics.md``):

- apex–base: the mean longitudinal systolic strain of the LV wall length measured apex to mitral
  ring in 1266 healthy adults, −16.3 % (Støylen, Mølmen, Dalen 2019, Open Heart 6:e001050:
  HUNT3), i.e. d(ES)/d(ED) = :data:`NORMAL_APEX_BASE_ES_ED`. The reference *curve* has that
  amplitude and the timing of our own LV volume, d_ref(t)/d(ED) = 1 − 0.163·(V_ED − V(t))/SV,
  because long-axis shortening carries ~75 % of the stroke volume in the same cohort (Støylen et
  al. 2020, Open Heart 7:e001243): its RMS against ours measures amplitude and shape, not timing;
- RV basal dimension ED/ES: 1.45 ± 0.13 (Kou et al. 2014, the value the issue quotes);
- atrium–apex: no normal-adult time course is cited here; ours is reported alone.

Landmarks (material points, fixed (element, ξ) chosen once on the reference mesh,
:func:`landmarks`): the §5.2 points of :mod:`.metrics` (``apex_epi``, the mitral annulus nodes
and the mid/basal septum–free-wall rays) plus ``la_roof``, the LA endocardial point of highest z
(templates: z runs apex → base), where the mesh has an FE atrium (``la_endocardium``).

Distances (mm): ``apex_base`` |x_apex,epi − c_MV|, ``atrium_apex`` |x_la_roof − x_apex,epi|,
``lv_septum_lateral`` (LV–septum: LV septal to lateral endocardium, mid level),
``rv_septum_freewall`` (RV–septum: septal RV side to RV free-wall endocardium, mid level),
``rv_basal`` (the same ``RV_BASAL_BELOW_MM`` below the tricuspid annulus).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from shared.documents.mesh_document import MeshDocument
from shared.numerics.geometry import at_points

from .metrics import MaterialPoint, _face_samples, _pick, material_points

NORMAL_APEX_BASE_ES_ED = 1.0 - 0.163  # Støylen et al. 2019 (HUNT3): εL −16.3 %, apex to mitral ring
NORMAL_RV_BASAL_ED_ES = (1.45, 0.13)  # Kou et al. 2014: mean, SD
# Jafari 2019 §3.1: RMS differences (%) from the Kaggle MRI curves, and their RVb ratio ED/ES
PAPER = {"apex_base_rms_pct": 1.5, "atrium_apex_rms_pct": 1.7, "rv_basal_ed_es": 1.62}
DISTANCES = ("apex_base", "atrium_apex", "lv_septum_lateral", "rv_septum_freewall", "rv_basal")
_PAIRS = {
    "atrium_apex": ("la_roof", "apex_epi"),
    "lv_septum_lateral": ("lv_septal_mid", "lv_lateral_mid"),
    "rv_septum_freewall": ("rv_septal_mid", "rv_free_mid"),
    "rv_basal": ("rv_septal_basal", "rv_free_basal"),
}


@dataclass(frozen=True)
class Histories:
    """Landmark distances over one beat.

    ``t_s`` (n,): time from the beat's ventricular onset (s); ``lv_volume_ml`` (n,);
    ``distances_mm``: name → (n,) in mm (only those the mesh has landmarks for); ``i_ed`` /
    ``i_es``: the samples of largest / smallest LV volume.
    """

    t_s: NDArray[np.float64]
    lv_volume_ml: NDArray[np.float64]
    distances_mm: dict[str, NDArray[np.float64]]
    i_ed: int
    i_es: int

    def normalised(self, name: str) -> NDArray[np.float64]:
        """d(t)/d(ED) of one distance."""
        d = self.distances_mm[name]
        return d / d[self.i_ed]


def landmarks(mesh: MeshDocument) -> dict[str, MaterialPoint | tuple[int, ...]]:
    """The material points of :func:`.metrics.material_points` plus ``la_roof`` (FE atrium only)."""
    out = dict(material_points(mesh))
    if "la_endocardium" in mesh.face_sets and len(mesh.face_sets["la_endocardium"]):
        el, xi, pos = _face_samples(mesh, mesh.face_sets["la_endocardium"], mesh.element_values())
        out["la_roof"] = _pick(el, xi, pos, int(np.argmax(pos[:, 2])))
    return out


def landmark_positions(
    mesh: MeshDocument, points: dict, parameters: NDArray[np.float64]
) -> dict[str, NDArray[np.float64]]:
    """Positions (S, 3) in mm of every landmark in states ``parameters`` (S, P, 3).

    ``mitral_centroid`` is the mean of the mitral annulus nodes' position parameters.
    """
    par = np.asarray(parameters, dtype=float)
    if par.ndim == 2:
        par = par[None]
    names = [k for k, v in points.items() if isinstance(v, MaterialPoint)]
    els = [points[k].element for k in names]
    xis = [points[k].xi for k in names]
    out = {k: np.empty((par.shape[0], 3)) for k in names}
    for s in range(par.shape[0]):
        pos, _ = at_points(mesh.element_values(par[s]), els, xis)
        for j, k in enumerate(names):
            out[k][s] = pos[j]
    if "mitral_nodes" in points:
        out["mitral_centroid"] = par[:, mesh.position_parameter[list(points["mitral_nodes"])]].mean(axis=1)
    return out


def distance_series(positions: dict[str, NDArray[np.float64]]) -> dict[str, NDArray[np.float64]]:
    """The :data:`DISTANCES` (S,) in mm from landmark positions (S, 3) (missing landmarks: left out)."""
    pairs = {"apex_base": ("apex_epi", "mitral_centroid"), **_PAIRS}
    return {
        k: np.linalg.norm(positions[a] - positions[b], axis=1)
        for k, (a, b) in pairs.items()
        if a in positions and b in positions
    }


def beat_histories(mesh: MeshDocument, solution, beat: int = -1) -> Histories:
    """:class:`Histories` of one beat of a beat-protocol solution document (playback states).

    ``mesh`` is the reference the beat ran on (its landmarks are chosen there).
    """
    b = solution.beat["beats"][beat]
    t = np.asarray(solution.time)
    sel = np.flatnonzero((t >= b["t_start"] - 1e-9) & (t <= b["t_end"] + 1e-9))
    cav = solution.beat["chambers"].get("lv", next(iter(solution.beat["chambers"].values())))
    v = np.asarray(solution.cavity_volumes[cav], dtype=float)[sel]
    pos = landmark_positions(mesh, landmarks(mesh), np.asarray(solution.parameters)[sel])
    return Histories(t[sel] - b["t_start"], v, distance_series(pos), int(np.argmax(v)), int(np.argmin(v)))


def reference_apex_base(lv_volume_ml: NDArray[np.float64], es_ed: float = NORMAL_APEX_BASE_ES_ED):
    """The normal-adult normalised apex–base curve on our beat's timing (module docstring).

    1 − (1 − es_ed)·(V_ED − V)/(V_ED − V_ES): 1 at ED, ``es_ed`` at ES.
    """
    v = np.asarray(lv_volume_ml, dtype=float)
    return 1.0 - (1.0 - es_ed) * (v.max() - v) / (v.max() - v.min())


def rms_pct(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    """Root-mean-square difference of two normalised curves, in percent (of the ED value 1)."""
    return 100.0 * float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


def summary(h: Histories) -> dict[str, dict[str, float]]:
    """Per distance: ED, ES, min and max (mm), its ratio (ES/ED; ``rv_basal`` ED/ES), the normalised
    minimum and, for ``apex_base``, the RMS (%) against :func:`reference_apex_base`."""
    out: dict[str, dict[str, float]] = {}
    for k, d in h.distances_mm.items():
        ed, es = float(d[h.i_ed]), float(d[h.i_es])
        row = {
            "ed_mm": ed,
            "es_mm": es,
            "min_mm": float(d.min()),
            "max_mm": float(d.max()),
            "ratio": ed / es if k == "rv_basal" else es / ed,
            "ratio_kind": "ED/ES" if k == "rv_basal" else "ES/ED",
            "min_normalised": float(d.min() / ed),
        }
        if k == "apex_base":
            row["rms_vs_reference_pct"] = rms_pct(h.normalised(k), reference_apex_base(h.lv_volume_ml))
        out[k] = row
    return out


__all__ = [
    "DISTANCES",
    "NORMAL_APEX_BASE_ES_ED",
    "NORMAL_RV_BASAL_ED_ES",
    "PAPER",
    "Histories",
    "beat_histories",
    "distance_series",
    "landmark_positions",
    "landmarks",
    "reference_apex_base",
    "rms_pct",
    "summary",
]

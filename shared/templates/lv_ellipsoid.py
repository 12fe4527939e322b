"""The Land et al. (2015) truncated-ellipsoid left ventricle as a tricubic-Hermite mesh.

Geometry (``../shared/docs/verification-benchmarks.md`` §2, Problem 2)::

    x = r_s(t) sin u cos v,  y = r_s(t) sin u sin v,  z = r_l(t) cos u
    r_s(t) = 7 + 3 t,  r_l(t) = 17 + 3 t            (t = 0 endocardium, 1 epicardium)
    u = -pi + eta (u_base(t) + pi),  u_base(t) = -arccos(5 / r_l(t))   (base plane z = 5)

The transmural family is the one the benchmark's fibre rule uses (§2 Problem 3), so
the parametric t of a point is its fibre-rule t. xi1 runs with v (circumferential), xi2
apex to base, xi3 endocardium to epicardium. The apex is a row of collapsed nodes
(:mod:`shared.templates.parametric`).
"""

from __future__ import annotations

import numpy as np

from ..documents.mesh_document import MeshDocument
from ..numerics import jets
from .assemble import document_from_parametric, grid_faces
from .parametric import build_parametric_mesh

ENDO_RS, ENDO_RL, EPI_RS, EPI_RL, BASE_Z = 7.0, 17.0, 10.0, 20.0, 5.0

# size presets: (endo (r_s, r_l), epi (r_s, r_l), base_z), mm. "land" is the benchmark LV;
# "human" an unloaded adult LV with the closed-form cavity 50.2 mL and wall 129.8 mL (Jafari 2019
# report an unloaded LV cavity of 49 mL; an LV wall of ~130 mL is ~137 g at 1.05 g/mL).
SIZES: dict[str, tuple[tuple[float, float], tuple[float, float], float]] = {
    "land": ((ENDO_RS, ENDO_RL), (EPI_RS, EPI_RL), BASE_Z),
    "human": ((19.0, 46.0), (33.5, 56.0), 14.0),
}


def lv_ellipsoid(
    circumferential: int = 12,
    longitudinal: int = 6,
    transmural: int = 1,
    endo: tuple[float, float] | None = None,
    epi: tuple[float, float] | None = None,
    base_z: float | None = None,
    size: str = "land",
) -> MeshDocument:
    """Build the LV template.

    Parameters
    ----------
    circumferential, longitudinal, transmural : int
        Element counts around, apex to base, and through the wall.
    endo, epi : (float, float)
        Short and long semi-axes (mm) of the endocardial and epicardial ellipsoids.
    base_z : float
        Height (mm) of the base plane; the apex is at z = -r_l.
    size : {"land", "human"}
        Preset for ``endo``, ``epi`` and ``base_z`` where they are not given (:data:`SIZES`):
        the Land benchmark LV (default) or an unloaded adult human LV.

    Returns
    -------
    MeshDocument
        Face sets ``endocardium``, ``epicardium``, ``base``; node sets ``base``,
        ``apex_endo``, ``apex_epi``, ``apex``, ``endocardium``, ``epicardium``; element set
        ``LV``; cavity ``lv`` bounded by ``endocardium``.
    """
    if min(circumferential, longitudinal, transmural) < 1 or circumferential < 3:
        raise ValueError("need at least 3 circumferential and 1 longitudinal/transmural element")
    if size not in SIZES:
        raise ValueError(f"size must be one of {sorted(SIZES)}, got {size!r}")
    endo = SIZES[size][0] if endo is None else (endo[0], endo[1])
    epi = SIZES[size][1] if epi is None else (epi[0], epi[1])
    base_z = SIZES[size][2] if base_z is None else float(base_z)
    (rs0, rl0), (rs1, rl1) = endo, epi

    def mapping(v: jets.Jet, eta: jets.Jet, t: jets.Jet) -> tuple[jets.Jet, jets.Jet, jets.Jet]:
        rs = rs0 + (rs1 - rs0) * t
        rl = rl0 + (rl1 - rl0) * t
        u_base = -jets.arccos(base_z / rl)
        u = -np.pi + eta * (u_base + np.pi)
        su = jets.sin(u)
        # sin u < 0 on the whole wall, so increasing v turns clockwise seen from the base;
        # with eta apex-to-base and t outward that makes (v, eta, t) right-handed.
        return rs * su * jets.cos(v), rs * su * jets.sin(v), rl * jets.cos(u)

    v = np.linspace(-np.pi, np.pi, circumferential + 1)
    eta = np.linspace(0.0, 1.0, longitudinal + 1)
    t = np.linspace(0.0, 1.0, transmural + 1)
    pm = build_parametric_mesh(mapping, v, eta, t, periodic_v=True, collapse=(True, False))
    g = pm.node_grid
    node_sets = {
        "base": np.unique(g[:, -1, :]),
        "apex_endo": np.unique(g[:, 0, 0]),
        "apex_epi": np.unique(g[:, 0, -1]),
        "apex": np.unique(g[:, 0, :]),
        "endocardium": np.unique(g[:, :, 0]),
        "epicardium": np.unique(g[:, :, -1]),
    }
    face_sets = {
        "endocardium": grid_faces(pm, axis=2, index=0, side=0),
        "epicardium": grid_faces(pm, axis=2, index=transmural - 1, side=1),
        "base": grid_faces(pm, axis=1, index=longitudinal - 1, side=1),
    }
    return document_from_parametric(
        pm,
        node_sets=node_sets,
        face_sets=face_sets,
        element_sets={"LV": np.arange(pm.elements.shape[0])},
        cavities={"lv": "endocardium"},
        metadata={
            "generator": "hermite-heart template lv-ellipsoid",
            "template": {
                "name": "lv-ellipsoid",
                "circumferential": circumferential,
                "longitudinal": longitudinal,
                "transmural": transmural,
                "endo": list(endo),
                "epi": list(epi),
                "base_z": base_z,
                "size": size,
            },
        },
    )


def exact_cavity_volume(rs: float = ENDO_RS, rl: float = ENDO_RL, base_z: float = BASE_Z) -> float:
    """Volume (mm^3) of the truncated ellipsoid cavity: pi rs^2 [z - z^3/(3 rl^2)] from -rl to base_z."""

    def f(z: float) -> float:
        return z - z**3 / (3 * rl**2)

    return float(np.pi * rs**2 * (f(base_z) - f(-rl)))


def exact_wall_volume() -> float:
    """Wall volume (mm^3) of the Land LV: epicardial minus endocardial truncated ellipsoid."""
    return exact_cavity_volume(EPI_RS, EPI_RL) - exact_cavity_volume(ENDO_RS, ENDO_RL)

"""Where a four-chamber fit misses its target: the distances per face and per target region.

Usage::

    hermite-heart anatomy target --heart four-chamber --out human_4ch.npz
    hermite-heart template four-chamber --anatomy human --control --out h4_control.json
    python tools/four_chamber_error_map.py h4_control.json human_4ch.npz [--worst 10] [--json map.json]

Prints, for the derived mesh of a control mesh fitted by ``anatomy fit --heart four-chamber``:

* the ``--worst`` faces by their largest surface -> target distance (``info --against``'s
  6 x 6 samples per face): the surface, the element, its layout tag (for the RA-as-dome layout,
  e.g. ``sheet a j``: RV/RA sheet column a, row j; ``side``: the LV/LA capsule; ``roof``,
  ``cap``), its derived minimum scaled Jacobian, where the face's centre is (mm) and the target
  ring (mitral, aortic, tricuspid, pulmonary, SVC, IVC, PV) or the apex nearest it;
* target -> surface per target surface and region (each target vertex binned by the ring or apex
  nearest it): RMS, max, and the share of vertices more than 3 mm off;
* the elements at the quality floor (derived minimum scaled Jacobian below 0.21), with their tags;
* each orifice of the fit beside the target's (:func:`mesh_rings`): the centres' distance, both
  centres' azimuth about the LV axis (z) and height, both radii.

``--json`` also writes per face (element, local face, surface, rms, max, centre, ...) and per
target vertex (its distance). ``tools/render_four_chamber_fit.py --error`` draws the faces
coloured by distance.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from shared.documents import document_files  # noqa: E402
from shared.modelling.surface_projection import project_to_mesh  # noqa: E402
from shared.modelling.surface_target import SurfaceTarget, face_grid_points  # noqa: E402
from shared.numerics.geometry import at_points  # noqa: E402
from shared.numerics.tessellation import tessellate  # noqa: E402
from shared.numerics.topology import face_xi  # noqa: E402
from shared.subdivision.control_mesh import ControlMesh  # noqa: E402
from shared.subdivision.derive import derive  # noqa: E402
from solver_service.anatomy.four_chamber_fit import SURFACES  # noqa: E402
from solver_service.anatomy.orifice_rings import VEINS, Ring, orifice_rings, rim_loops, ring_of  # noqa: E402

FLOOR_SHOWN = 0.21  # elements listed as "at the floor" (the fit's floor is 0.201)
OFF = 3.0  # mm: the max bound; the share of target vertices beyond it is printed


def layout_tags(control: ControlMesh) -> list[str] | None:
    """Each hex's layout tag (``"sheet a j"`` ...) for the RA-as-dome layout, rebuilt from the
    control's ``metadata.template`` options (hex order does not depend on the sizes), or None for
    another layout."""
    t = control.metadata.get("template", {})
    if t.get("ra") != "dome":
        return None
    from shared.templates.anatomical_four_chamber_dome import dome_holes, dome_mesh
    from shared.templates.capsule import CapsuleChart
    from shared.templates.four_chamber import _checked_shape
    from shared.templates.shell_geometry import insertion_band_rad

    k, rv, ra = t["k"], t["rows_v"], t["rows_a"]
    shape = _checked_shape(
        tuple(t["lv_endo"]), tuple(t["lv_epi"]), t["base_z"], tuple(t["la_axes"]), t["la_wall"],
        5.5, t["rv_half_angle"], k, rv, ra,
    )  # fmt: skip
    ch = CapsuleChart(k, rv, ra)
    half = np.radians(t["rv_half_angle"])
    # the slot layouts ("slot", "crista"): the dome's hexes, their own IVC place
    slot = t.get("aortic") in ("slot", "crista")
    m_range = (3, k) if t.get("aortic") == "slot" else None
    m = t["ra_columns"]
    build, _ = dome_mesh(
        ch, shape, m, tuple(t["lv_endo"]), tuple(t["lv_epi"]), half,
        insertion_band_rad(None, t["rv_half_angle"]), np.radians(t["cap_angle"]) / (np.pi / 4),
        t["rv_depth"], t["rv_wall"], t["ra_depth"], t["ra_wall"], m_range=m_range,
    )  # fmt: skip
    if slot:
        from shared.templates.anatomical_four_chamber_slot import slot_holes

        holes = slot_holes(ch, m, t.get("caval_hexes", 1), t.get("ivc_column", m - 1))
    else:
        holes = dome_holes(ch, m, t.get("caval_hexes", 1))
    gone = {g for group in holes.values() for g in group}
    tags = [" ".join(map(str, tag)) for tag in build.tags if tag not in gone]
    if len(tags) != control.n_elements:
        return None
    return tags


def landmarks(target: SurfaceTarget) -> dict[str, np.ndarray]:
    """Points (n, 3) of each named place: the target's rings (their rim vertices), the PVs as one,
    and the apex (the LV epicardium's lowest target vertex)."""
    rings = orifice_rings(target)
    out = {n: r.points for n, r in rings.items() if not n.startswith("pv_")}
    out["PV"] = np.vstack([r.points for n, r in rings.items() if n.startswith("pv_")])
    epi = target.vertices["epicardium"]
    out["apex"] = epi[[np.argmin(epi[:, 2])]]
    return out


def nearest_place(points: np.ndarray, places: dict[str, np.ndarray]) -> tuple[list[str], np.ndarray]:
    """For each of ``points`` (P, 3): the nearest place's name and its distance (mm)."""
    names = list(places)
    d = np.stack([np.linalg.norm(points[:, None] - places[n][None], axis=2).min(axis=1) for n in names], 1)
    i = np.argmin(d, axis=1)
    return [names[j] for j in i], d[np.arange(len(points)), i]


def surface_rims(mesh, names=SURFACES[:4], n: int = 6) -> dict[str, tuple[list[np.ndarray], np.ndarray]]:
    """Per surface of ``names``: the points (k, 3) of each open rim loop of its n x n tessellation
    (welded, so a rim is where the surface ends), and the mean (3,) of all its points (mm)."""
    X = mesh.element_values()
    out = {}
    for name in names:
        t = tessellate(X, mesh.elements, mesh.face_sets[name], n)
        p, _ = at_points(X, t.element, t.xi)
        out[name] = ([p[loop] for loop in rim_loops(t.triangles())], p.mean(axis=0))
    return out


def _on(P: np.ndarray, Q: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """Mask of the points P (k, 3) that are also points of Q (m, 3), within ``tol`` mm."""
    return np.linalg.norm(P[:, None] - Q[None], axis=2).min(axis=1) < tol


def mesh_rings(mesh, n: int = 6) -> dict[str, Ring]:
    """The fit's orifices as rings (centre, mean radius, plane normal), named as the target's by
    :func:`~solver_service.anatomy.four_chamber_fit.orifice_rings`, from the open rims of the
    derived endocardia (:func:`surface_rims`).

    The target's LV (RV) endocardium has two rims, the mitral and aortic (tricuspid and
    pulmonary). The layout's has one: the ventricle's top is one opening, which the atrium's
    floor meets along the valve ring and the aortic (pulmonary) slot's lips leave open. So the
    mitral (tricuspid) ring is the ventricle's rim points that are also the atrium's, and the
    aortic (pulmonary) ring is the rest of the two rims: the slot's floor lip and its ceiling
    lip. The atrium's other rims are the veins': the RA's, the higher the SVC; the LA's four,
    numbered by angle round the LA's centroid as the target's. Raises ValueError when a surface
    does not have those rims."""
    surfaces = surface_rims(mesh, n=n)
    rims = {name: loops for name, (loops, _) in surfaces.items()}
    out: dict[str, Ring] = {}
    for v, a, ring, slot, veins in (
        ("lv_endocardium", "la_endocardium", "mitral", "aortic", 4),
        ("rv_endocardium", "ra_endocardium", "tricuspid", "pulmonary", 2),
    ):
        if len(rims[v]) != 1:
            raise ValueError(f"fit {v}: expected 1 rim (its top), found {len(rims[v])}")
        top = rims[v][0]
        meets = [r for r in rims[a] if _on(r, top).any()]
        others = [r for r in rims[a] if not _on(r, top).any()]
        if len(meets) != 1 or len(others) != veins:
            raise ValueError(f"fit {a}: expected 1 rim on the {v} and {veins} vein rims")
        shared, floor = _on(top, meets[0]), meets[0]
        if shared.all() or shared.sum() < 3:
            raise ValueError(f"fit {v}: its rim has no {slot} slot beside the {ring} ring")
        out[ring] = ring_of(top[shared])
        out[slot] = ring_of(np.vstack([top[~shared], floor[~_on(floor, top)]]))
        if a == "ra_endocardium":
            out["svc"], out["ivc"] = (ring_of(r) for r in sorted(others, key=lambda r: -r.mean(axis=0)[2]))
        else:
            c = surfaces[a][1]
            others.sort(key=lambda r: np.mod(np.arctan2(*(r.mean(axis=0) - c)[[1, 0]]), 2 * np.pi))
            out.update((name, ring_of(r)) for name, r in zip(VEINS, others, strict=True))
    return out


def paired_veins(ours: dict[str, Ring], theirs: dict[str, Ring]) -> dict[str, Ring]:
    """``ours`` with its pulmonary veins renamed to the target's they sit nearest: of the 24
    pairings, the one with the least sum of centre distances. (Both are numbered by angle round
    their own LA's centroid, so one vein across the first angle renumbers all four.)"""
    best = min(
        itertools.permutations(VEINS),
        key=lambda perm: sum(
            np.linalg.norm(ours[a].centre - theirs[b].centre) for a, b in zip(perm, VEINS, strict=True)
        ),
    )
    return {**ours, **{b: ours[a] for a, b in zip(best, VEINS, strict=True)}}


def ring_lines(ours: dict[str, Ring], theirs: dict[str, Ring]) -> list[str]:
    """One line per orifice of ``theirs`` (the target's): the distance of our centre from theirs,
    both azimuths about z (degrees from +x), heights z and radii (mm); our veins paired to the
    target's by :func:`paired_veins`."""

    def az(c: np.ndarray) -> float:
        return float(np.degrees(np.arctan2(c[1], c[0])))

    ours = paired_veins(ours, theirs)

    lines = ["orifices, the fit's against the target's (mm; azimuth about z, degrees from +x; veins paired):",
             "ring        offset   azimuth ours/target   z ours/target   radius ours/target"]  # fmt: skip
    for name, t in theirs.items():
        o = ours[name]
        off = np.linalg.norm(o.centre - t.centre)
        z, r = f"{o.centre[2]:6.1f} {t.centre[2]:6.1f}", f"{o.radius:6.1f} {t.radius:6.1f}"
        lines.append(f"{name:10s} {off:7.1f}   {az(o.centre):8.0f} {az(t.centre):5.0f}        {z}     {r}")
    return lines


def face_map(mesh, target: SurfaceTarget, samples: int = 6, names=SURFACES) -> list[dict]:
    """Per face of each of ``names`` (default: the five fitted surfaces): element, local face,
    surface, rms, max (mm), centre (mm)."""
    rows = []
    X = mesh.element_values()
    for name in names:
        faces = mesh.face_sets[name]
        pts = face_grid_points(mesh, faces, samples)
        _, d = project_to_mesh(pts, target.vertices[name], target.triangles[name])
        d = d.reshape(len(faces), samples * samples)
        centre = np.vstack([at_points(X, np.array([e]), face_xi(int(lf), np.array([[0.5, 0.5]])))[0]
                            for e, lf in faces])  # fmt: skip
        for (e, lf), di, c in zip(faces, d, centre, strict=True):
            rows.append({"surface": name, "element": int(e), "face": int(lf),
                         "rms": float(np.sqrt(np.mean(di**2))), "max": float(di.max()),
                         "centre": [round(float(v), 1) for v in c]})  # fmt: skip
    return rows


def back_map(mesh, target: SurfaceTarget, n: int = 12) -> dict[str, np.ndarray]:
    """Per target surface: each target vertex's distance (mm) to the nearest of an n x n sampling
    of each face of the fitted surface of that name (12 x 12: spacing under 2 mm on the largest
    faces, so within ~1 mm of the distance to the surface itself)."""
    out = {}
    for name in SURFACES:
        pts = face_grid_points(mesh, mesh.face_sets[name], n)
        V = target.vertices[name]
        out[name] = np.concatenate(
            [
                np.linalg.norm(V[s : s + 512, None] - pts[None], axis=2).min(axis=1)
                for s in range(0, len(V), 512)
            ]
        )
    return out


def _fmt(v) -> str:
    return "(" + ", ".join(f"{x:.1f}" for x in v) + ")"


def worst_lines(rows: list[dict], worst: int) -> list[str]:
    """The ``worst`` faces by their largest distance, one line each, and each surface's share of
    its squared misfit on its worst five faces."""
    lines = [f"worst {worst} faces, surface -> target (mm; 36 samples a face):",
             "surface            el tag            sJ   max   rms  centre           near"]  # fmt: skip
    for r in sorted(rows, key=lambda q: -q["max"])[:worst]:
        lines.append(f"{r['surface']:16s} {r['element']:4d} {r['tag']:12s} {r['sj']:5.2f} {r['max']:5.1f} "
                     f"{r['rms']:5.1f}  {_fmt(r['centre'])}  {r['near']} {r['near_mm']} mm")  # fmt: skip
    lines.append("share of each surface's squared misfit on its worst 5 faces:")
    for name in SURFACES:
        s = sorted((q["rms"] ** 2 for q in rows if q["surface"] == name), reverse=True)
        lines.append(f"  {name:16s} {sum(s[:5]) / sum(s):5.0%} of {len(s)} faces")
    return lines


def back_lines(target: SurfaceTarget, back: dict[str, np.ndarray], places) -> list[str]:
    """Target -> surface per surface and per region (the nearest place), with the share > OFF mm."""
    lines = [f"target -> surface per region (vertices binned by the nearest place; share > {OFF} mm):"]
    for name in SURFACES:
        d = back[name]
        w = np.array(nearest_place(target.vertices[name], places)[0])
        line = [f"{name}: all {np.sqrt(np.mean(d**2)):.2f} / {d.max():.1f}"]
        for place in places:
            dd = d[w == place]
            if dd.size >= 10:
                rms, share = np.sqrt(np.mean(dd**2)), np.mean(dd > OFF)
                line.append(f"{place} {rms:.1f}/{dd.max():.1f} ({share:.0%} of {dd.size})")
        lines.append("  " + "; ".join(line))
        if (d > OFF).any():
            far, at = target.vertices[name][d > OFF].mean(axis=0), target.vertices[name][np.argmax(d)]
            lines.append(f"    far vertices' centroid {_fmt(far)}, worst at {_fmt(at)}")
    return lines


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("control", type=Path, help="fitted control mesh (anatomy fit --heart four-chamber)")
    p.add_argument("target", type=Path, help="its target (anatomy target --heart four-chamber)")
    p.add_argument("--worst", type=int, default=10, help="how many of the worst faces to list")
    p.add_argument("--json", type=Path, help="write the per-face and per-vertex map here")
    args = p.parse_args(argv)
    control = ControlMesh.from_dict(document_files.load(args.control))
    target = SurfaceTarget.from_dict(document_files.load(args.target))
    mesh, report = derive(control)
    sj = np.asarray(report.min_scaled_jacobian)
    tags = layout_tags(control) or [""] * control.n_elements
    places = landmarks(target)
    rows = face_map(mesh, target)
    where, dist = nearest_place(np.array([r["centre"] for r in rows]), places)
    for r, w, d in zip(rows, where, dist, strict=True):
        r.update(near=w, near_mm=round(float(d), 1), tag=tags[r["element"]], sj=float(sj[r["element"]]))
    back = back_map(mesh, target)
    low = np.flatnonzero(sj < FLOOR_SHOWN)
    lines = [*worst_lines(rows, args.worst), "", *back_lines(target, back, places), ""]
    lines += [*ring_lines(mesh_rings(mesh), orifice_rings(target)), ""]
    lines.append(
        f"elements at the quality floor (derived min scaled Jacobian < {FLOOR_SHOWN}; min {sj.min():.4f}):"
    )
    for e in low[np.argsort(sj[low])]:
        chamber = "/".join(n for n in ("LV", "RV", "LA", "RA") if e in control.element_sets[n])
        centre = mesh.node_positions[mesh.elements[e]].mean(axis=0)
        lines.append(f"  {e:4d} {tags[e]:12s} {chamber:4s} {sj[e]:.4f}  centre {_fmt(centre)}")
    print("\n".join(lines))
    if args.json:
        vertices = {n: {"distance": back[n].round(2).tolist()} for n in SURFACES}
        args.json.write_text(json.dumps({"faces": rows, "vertices": vertices}))
    return 0


if __name__ == "__main__":
    sys.exit(main())

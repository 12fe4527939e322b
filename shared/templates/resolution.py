"""Template resolutions: the ``coarse`` / ``default`` / ``fine`` meshes of each heart template.

One table for the add-on's Mesh panel, the headless tools and the reproduction
(``solver_service.reproduction.jafari2019`` names its levels ``draft`` / ``coarse`` / ``refined``
and maps them onto this table). :func:`resolution_options` gives the keyword arguments of the
template builder (:data:`shared.templates.TEMPLATES`, or the control-mesh builder of
:func:`shared.subdivision.template_control_mesh`, which takes the same options): the
discretisation of :data:`RESOLUTIONS` merged with the shape of :data:`GEOMETRIES`.

Element counts (:data:`ELEMENT_COUNTS`; the derived heart mesh has the control mesh's elements,
so the count does not depend on the geometry) and the minimum scaled Jacobian of the derived
mesh on the default geometry (``tests/templates/test_resolution.py`` builds and checks them):

=============  ==========================  ===========================  ===========================
template       coarse                      default                      fine
=============  ==========================  ===========================  ===========================
lv-ellipsoid   8 x 4 x 1: 28 (0.859)       12 x 6 x 1: 69 (0.726)       16 x 8 x 1: 128 (0.346)
biventricular  k 3, rows 3: 63 (0.231)     k 4, rows 4: 108 (0.281)     k 5, rows 5: 165 (0.282)
four-chamber   k 4, rows 5/4: 230 (0.284)  k 5, rows 6/4: 322 (0.270)   k 5, rows 7/5: 376 (0.240)
=============  ==========================  ===========================  ===========================

Why these:

- lv-ellipsoid: a multiple of 4 around (the apex pole is capped by a grid patch, which needs it);
  the pole caps replace the apical fan, hence 28 = 32 - 4 elements at 8 x 4 x 1.
- biventricular: the regular insertion with a fixed 15-degree insertion band
  (:data:`INSERTION_BAND_DEG`): with uniform columns the RV's insertion wedges are 77/k degrees
  wide and a refinement changes the geometry (RV free wall 40 / 37 / 33 mL at k 2 / 3 / 4); with
  the band the RV wall is 31.8 / 31.2 / 30.8 mL at k 3 / 4 / 5. ``default`` (k 4) is the
  reproduction's calibrated mesh (its ``coarse``): on the beat RV work moved 7.1 % from k 3 to
  k 4 and 4.6 % from k 4 to k 5, the other headline numbers <= 2.9 % and <= 1.4 %. k 2 is not
  offered: its RV cap-row wedges span the half cap to the apex (min scaled Jacobian 0.02).
- four-chamber: k >= 4, rows_v >= 5, rows_a >= 4 leave room for the orifices, so ``coarse`` is the
  smallest mesh (the reproduction's ``coarse``) and ``fine`` the reproduction's ``refined``;
  ``default`` refines the circumference and the ventricles (k 5, rows_v 6; rows_a 5 at k 5 drops
  the min scaled Jacobian to 0.19). The template's own default (k 5, rows 8/6, 430 elements)
  inverts an element on the unloaded geometry (min scaled Jacobian -0.11) and is not offered.
"""

from __future__ import annotations

from typing import Any

from ..documents.errors import DocumentError

LEVELS = ("coarse", "default", "fine")
# Width (deg) of the biventricular and four-chamber columns either side of the septum, where the
# RV's insertion wedges stand: fixed, so that a refinement keeps the RV wall's geometry.
INSERTION_BAND_DEG = 15.0

RESOLUTIONS: dict[str, dict[str, dict[str, Any]]] = {
    "lv-ellipsoid": {
        "coarse": {"circumferential": 8, "longitudinal": 4, "transmural": 1},
        "default": {"circumferential": 12, "longitudinal": 6, "transmural": 1},
        "fine": {"circumferential": 16, "longitudinal": 8, "transmural": 1},
    },
    "biventricular": {
        level: {"k": k, "rows": k, "insertion": "regular", "insertion_band": INSERTION_BAND_DEG}
        for level, k in (("coarse", 3), ("default", 4), ("fine", 5))
    },
    "four-chamber": {
        level: {"k": k, "rows_v": rows_v, "rows_a": rows_a, "insertion_band": INSERTION_BAND_DEG}
        for level, (k, rows_v, rows_a) in (
            ("coarse", (4, 5, 4)),
            ("default", (5, 6, 4)),
            ("fine", (5, 7, 5)),
        )
    },
}
ELEMENT_COUNTS: dict[str, dict[str, int]] = {
    "lv-ellipsoid": {"coarse": 28, "default": 69, "fine": 128},
    "biventricular": {"coarse": 63, "default": 108, "fine": 165},
    "four-chamber": {"coarse": 230, "default": 322, "fine": 376},
}

# Template shapes (mm; the builders' parameters). "unloaded" (the default of the ventricular
# templates) is the zero-pressure reference sized to the unloaded volumes of Jafari et al. 2019
# (LV 49 / RV 47 mL): the LV of ``lv-ellipsoid --size human`` (endocardium 19 x 46, epicardium
# 33.5 x 56, base plane 14 mm; LV cavity 49.8 mL, wall 129.5 mL) with the RV 15 mm deep and a
# 4 mm free wall (biventricular: RV cavity 46.7 mL, free wall 31.2 mL at k 4); on the four-chamber
# heart the atria are scaled with the mitral ring (LA endocardium 21 x 20 mm, RA 10 mm deep: LA
# 31.0 / RA 25.0 mL at zero pressure). The beat inflates it to the pre-run's end-diastolic
# pressures. "ed": the templates' own end-diastolic-sized defaults (biventricular LV 115.5 / RV
# 129.0 mL; four-chamber LV 115 / RV 128 / LA 79 / RA 74 mL), to be unloaded before a beat.
# lv-ellipsoid: "human" (unloaded adult LV, cavity 50.2 mL) or "land" (the Land 2015 benchmark LV).
GEOMETRIES: dict[str, dict[str, dict[str, Any]]] = {
    "lv-ellipsoid": {"human": {"size": "human"}, "land": {"size": "land"}},
    "biventricular": {
        "unloaded": {
            "lv_endo": (19.0, 46.0),
            "lv_epi": (33.5, 56.0),
            "base_z": 14.0,
            "rv_depth": 15.0,
            "rv_wall": 4.0,
        },
        "ed": {},
    },
    "four-chamber": {
        "unloaded": {
            "lv_endo": (19.0, 46.0),
            "lv_epi": (33.5, 56.0),
            "base_z": 14.0,
            "la_axes": (21.0, 20.0),
            "rv_depth": 15.0,
            "ra_depth": 10.0,
        },
        "ed": {},
    },
}
DEFAULT_GEOMETRY = {"lv-ellipsoid": "human", "biventricular": "unloaded", "four-chamber": "unloaded"}


def _check(template: str, resolution: str, geometry: str | None) -> str:
    if template not in RESOLUTIONS:
        raise DocumentError("template", f"no resolutions for {template!r}; choose from {sorted(RESOLUTIONS)}")
    if resolution not in RESOLUTIONS[template]:
        raise DocumentError("resolution", f"must be one of {list(LEVELS)}, got {resolution!r}")
    geometry = DEFAULT_GEOMETRY[template] if geometry is None else geometry
    if geometry not in GEOMETRIES[template]:
        raise DocumentError(
            "geometry", f"{template}: must be one of {sorted(GEOMETRIES[template])}, got {geometry!r}"
        )
    return geometry


def resolution_options(
    template: str, resolution: str = "coarse", geometry: str | None = None
) -> dict[str, Any]:
    """The template builder's keyword arguments for a resolution and geometry.

    Parameters
    ----------
    template : {"lv-ellipsoid", "biventricular", "four-chamber"}
    resolution : {"coarse", "default", "fine"}
        :data:`RESOLUTIONS` (element counts :data:`ELEMENT_COUNTS`).
    geometry : str, optional
        A key of ``GEOMETRIES[template]``; default :data:`DEFAULT_GEOMETRY` (the unloaded heart).

    Returns
    -------
    dict
        A new dict (safe to modify): the discretisation and the shape (lengths in mm).

    Raises
    ------
    DocumentError
        Naming ``template``, ``resolution`` or ``geometry`` when it is unknown.
    """
    geometry = _check(template, resolution, geometry)
    return {**RESOLUTIONS[template][resolution], **GEOMETRIES[template][geometry]}


def element_count(template: str, resolution: str) -> int:
    """Elements of the template's mesh at ``resolution`` (any geometry); DocumentError if unknown."""
    _check(template, resolution, None)
    return ELEMENT_COUNTS[template][resolution]


__all__ = [
    "DEFAULT_GEOMETRY",
    "ELEMENT_COUNTS",
    "GEOMETRIES",
    "INSERTION_BAND_DEG",
    "LEVELS",
    "RESOLUTIONS",
    "element_count",
    "resolution_options",
]

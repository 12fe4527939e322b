"""The AHA-like labelling of the ventricular templates' walls: bands, sectors and their element sets.

Shared by :mod:`.biventricular` and :mod:`.four_chamber`: each LV wall hex is labelled by the
azimuth of its centre (septal where the RV sits, anterior, lateral, inferior) and its height
(basal, mid, apical thirds from the apex to the base plane); RV hexes by their band alone.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

BANDS = ("basal", "mid", "apical")
SECTORS = ("anterior", "lateral", "inferior", "septal")


def wall_regions(
    P: FloatArray, H: IntArray, epi_long: float, base_z: float, rv_half_angle: float
) -> tuple[NDArray[np.str_], NDArray[np.str_]]:
    """AHA-like band (basal/mid/apical) and sector (septal/anterior/lateral/inferior) of each hex.

    By the azimuth of the hex centre (septal within ``rv_half_angle`` of +x, where the RV sits)
    and its height from the apex (z = −``epi_long``) to the base plane in thirds; used for the
    per-region element sets of the biventricular and four-chamber templates.
    """
    cen = P[H].mean(axis=1)
    phi_c = np.degrees(np.arctan2(cen[:, 1], cen[:, 0]))
    z_rel = (cen[:, 2] + epi_long) / (base_z + epi_long)
    band = np.where(z_rel > 2 / 3, "basal", np.where(z_rel > 1 / 3, "mid", "apical"))
    sector = np.where(
        np.abs(phi_c) <= rv_half_angle,
        "septal",
        np.where(
            phi_c > 0,
            np.where(phi_c < 150, "anterior", "lateral"),
            np.where(phi_c > -150, "inferior", "lateral"),
        ),
    )
    return band, sector


def aha_element_sets(
    P: FloatArray,
    H: IntArray,
    lv_side: IntArray,
    rv: IntArray,
    epi_long: float,
    base_z: float,
    rv_half_angle: float,
) -> dict[str, IntArray]:
    """Element sets ``{band}_{sector}`` of the LV side hexes ``lv_side`` and ``rv_{band}`` of the RV
    hexes ``rv`` (sorted indices into ``H``), the non-empty ones, band by band.

    Parameters
    ----------
    P : ndarray, shape (N, 3)
        Control-mesh nodes (mm).
    H : ndarray of int, shape (E, 8)
        Control-mesh hexes.
    lv_side, rv : ndarray of int
        The LV wall hexes below the cap and the RV free-wall hexes.
    epi_long, base_z, rv_half_angle : float
        As :func:`wall_regions`.
    """
    band, sector = wall_regions(P, H, epi_long, base_z, rv_half_angle)
    sets: dict[str, IntArray] = {}
    for b in BANDS:
        for sname in SECTORS:
            sel = lv_side[(band[lv_side] == b) & (sector[lv_side] == sname)]
            if sel.size:
                sets[f"{b}_{sname}"] = sel
        sel = rv[band[rv] == b]
        if sel.size:
            sets[f"rv_{b}"] = sel
    return sets

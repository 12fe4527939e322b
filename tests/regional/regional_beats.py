"""The tiny infarcted LV beat of the regional tests (also read by tools/regional_images.py and
tests/blender_addon/test_beat_markers.py)."""

from __future__ import annotations

import sys
from pathlib import Path

# the solver tests' LV request (tests/solver/lv_beat_fixture.py: the former examples/beat_lv.py
# request, kept byte for byte): this tiny beat's regional figures were measured on it
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "solver"))


def tiny_infarct_request() -> dict:
    """One 0.8 s beat of the 4x2x1 human LV with a 16 % anterior-apical infarct (contractility
    0.1, :mod:`solver_service.reproduction.infarct`), steps of 10-20 ms, full Newton, states every
    20 ms: coarse on purpose, the cheapest beat where the infarct's shortening differs."""
    from lv_beat_fixture import beat_request

    from shared.templates.lv_ellipsoid import lv_ellipsoid
    from solver_service.reproduction.infarct import grow_infarct
    from solver_service.reproduction.protocol import with_element_set

    doc = lv_ellipsoid(4, 2, 1, size="human")
    doc = with_element_set(doc, "infarct", grow_infarct(doc, 0.15).elements)
    req = beat_request(mesh_doc=doc, beats=1, dt=0.01, dt_max=0.02, prerun_beats=1, state_every_ms=20.0)
    req["solver"].pop("strategy", None)
    req["beat"].update(relaxed_after_s=0.0)
    req["beat"]["active"]["contractility"] = [{"element_set": "infarct", "scale": 0.1}]
    return req

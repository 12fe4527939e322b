"""lv-ellipsoid size presets: the Land benchmark LV (default) and an unloaded adult human LV."""

from __future__ import annotations

import pytest

from shared.documents.mesh_summary import mesh_summary
from shared.templates import lv_ellipsoid
from shared.templates.lv_ellipsoid import SIZES, exact_cavity_volume


def _exact(size):
    (rs0, rl0), (rs1, rl1), bz = SIZES[size]
    cav = exact_cavity_volume(rs0, rl0, bz)
    return cav, exact_cavity_volume(rs1, rl1, bz) - cav


def test_human_size_volumes():
    cav, wall = _exact("human")
    # the closed forms of the preset: ~50 mL cavity (the paper's unloaded LV: 49 mL), ~130 mL wall
    assert cav == pytest.approx(50.2e3, rel=2e-3)
    assert wall == pytest.approx(129.8e3, rel=2e-3)
    s = mesh_summary(lv_ellipsoid(size="human"))
    # 12x6x1 default mesh: the Land LV's cavity error is -0.023 %; the same mesh on the human
    # preset (a similar aspect ratio) is within 0.1 % of the closed forms
    assert s["cavities_mm3"]["lv"] == pytest.approx(cav, rel=1e-3)
    assert s["wall_volume_mm3"] == pytest.approx(wall, rel=1e-3)


def test_land_stays_default():
    assert mesh_summary(lv_ellipsoid())["cavities_mm3"]["lv"] == pytest.approx(2492.1, rel=1e-3)
    explicit = lv_ellipsoid(size="human", base_z=10.0)
    assert explicit.metadata["template"]["base_z"] == 10.0
    with pytest.raises(ValueError, match="size"):
        lv_ellipsoid(size="giant")

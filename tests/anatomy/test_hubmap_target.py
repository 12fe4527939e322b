"""The stored HuBMAP targets (tests/data/anatomy/hubmap_male_*.npz): where the surfaces are.

The files are derived from the HuBMAP "Heart, Male" v1.2 GLB (CC BY 4.0, attribution beside
them) by ``hermite-heart anatomy target --source hubmap``; CI has no copy of the GLB, so these
tests check the stored result against what any correct split and frame must give, and the
benchmark at the end rebuilds it from the GLB where one is at hand (``HUBMAP_GLB``).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from shared.documents import document_files
from shared.modelling.surface_target import SurfaceTarget
from solver_service.anatomy.wall_surfaces import open_cavity_ml
from solver_service.cli import main

DATA = Path(__file__).resolve().parents[1] / "data" / "anatomy"
HEART = DATA / "hubmap_male_heart.npz"
VENTRICLES = DATA / "hubmap_male_ventricles.npz"
CELL = 2.5 * np.sqrt(3.0)  # the decimation moves a vertex by at most a 2.5 mm cell's diagonal


def _load(path: Path) -> SurfaceTarget:
    return SurfaceTarget.from_dict(document_files.load(path))


def test_files_and_attribution():
    heart, ventricles = _load(HEART), _load(VENTRICLES)
    assert heart.names == [
        "epicardium",
        "la_endocardium",
        "lv_endocardium",
        "ra_endocardium",
        "rv_endocardium",
    ]
    assert ventricles.names == ["epicardium", "lv_endocardium", "rv_endocardium"]
    for t in (heart, ventricles):
        assert "CC BY 4.0" in t.metadata["licence"]
        assert t.metadata["doi"] == "https://doi.org/10.48539/HBM373.VSTV.568"
        assert "Kristen Browne" in t.metadata["creators"] and t.metadata["changes"]
    assert (DATA / "hubmap_male_heart.ATTRIBUTION.md").is_file()
    assert HEART.stat().st_size + VENTRICLES.stat().st_size < 1_000_000


def test_frame():
    t = _load(HEART)
    lv, rv = t.vertices["lv_endocardium"], t.vertices["rv_endocardium"]
    # z along the LV's long axis: every mid-ventricular section of the LV cavity is centred on it
    # (within 3 mm, a tenth of its 30-40 mm diameter), the apex well below the valves
    for z in (-60.0, -45.0, -30.0, -15.0):
        ring = lv[np.abs(lv[:, 2] - z) < 2.5]
        assert np.hypot(*ring[:, :2].mean(axis=0)) < 3.0, z
    assert lv[:, 2].min() < -60.0
    # the RV towards +x, the atria above the AV plane z = 0, the RA on the RV's side of the LA
    assert rv[:, 0].mean() > 20.0 and abs(rv[:, 1].mean()) < 5.0
    la, ra = t.vertices["la_endocardium"].mean(axis=0), t.vertices["ra_endocardium"].mean(axis=0)
    assert la[2] > 10.0 and ra[2] > 10.0 and ra[0] > la[0] + 20.0
    # the ventricles file is cut at z = 0 (vertices move up to a cell's diagonal in the decimation)
    v = _load(VENTRICLES)
    assert all(v.vertices[n][:, 2].max() <= CELL for n in v.names)


def _radius_by_azimuth(V: np.ndarray, z: float, bins: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ring = V[np.abs(V[:, 2] - z) < 2.5]
    a = np.digitize(np.degrees(np.arctan2(ring[:, 1], ring[:, 0])), bins)
    r = np.hypot(ring[:, 0], ring[:, 1])
    lo = np.array([r[a == i].min() if np.any(a == i) else np.nan for i in range(1, bins.size)])
    hi = np.array([r[a == i].max() if np.any(a == i) else np.nan for i in range(1, bins.size)])
    return lo, hi


@pytest.mark.parametrize("path", [HEART, VENTRICLES], ids=["heart", "ventricles"])
def test_endocardia_inside_the_epicardium(path):
    # mid-ventricular sections, 20-degree sectors about the LV axis: the LV cavity's farthest
    # point lies at least 5 mm (half the thinnest LV wall the segmentation has, ~10 mm) inside
    # the epicardium's outermost one on the LV's free-wall side, and the RV cavity's farthest
    # point at least 1 mm (its wall is 3-5 mm) inside the epicardium where the RV lies (+x)
    t = _load(path)
    bins = np.arange(-180.0, 181.0, 20.0)
    mid = 0.5 * (bins[1:] + bins[:-1])
    for z in (-50.0, -40.0, -30.0, -20.0):
        _, lv = _radius_by_azimuth(t.vertices["lv_endocardium"], z, bins)
        _, rv = _radius_by_azimuth(t.vertices["rv_endocardium"], z, bins)
        _, epi = _radius_by_azimuth(t.vertices["epicardium"], z, bins)
        free = np.abs(mid) > 120.0
        assert np.all(epi[free] - lv[free] > 5.0), z
        right = (np.abs(mid) < 30.0) & np.isfinite(rv)
        assert right.sum() >= 2 and np.all(epi[right] - rv[right] > 1.0), z


def test_volumes():
    t = _load(HEART)
    m = t.metadata
    # the stored (decimated) LV cavity side encloses what the full-resolution one did (the
    # builder's figure) within 2 %: the decimation moves vertices by < 4.3 mm on a ~40 mm cavity
    assert open_cavity_ml(t.vertices["lv_endocardium"], t.triangles["lv_endocardium"]) == pytest.approx(
        m["lv_cavity_ml"], rel=0.02
    )
    # the segmentation's LV cavity: 54.6 mL, far below a normal male EDV (160 +- 27 mL, Kawel-Boehm
    # 2015): a small, post-mortem heart. The band (+-20 %) catches a lost cavity side or septum
    assert 44.0 < m["lv_cavity_ml"] < 66.0
    # its LV wall at 1.05 g/mL within 2 SD of the normal male LV mass, 134 +- 21 g (Kawel-Boehm
    # 2015 as quoted in docs/anatomy.md): the solid is the LV wall, not its cavity
    assert 134.0 - 42.0 < 1.05 * m["wall_ml_by_chamber"]["lv"] < 134.0 + 42.0


def test_cli_needs_the_glb(tmp_path, capsys):
    out = str(tmp_path / "t.npz")
    assert main(["anatomy", "target", "--source", "hubmap", "--out", out]) != 0
    assert "--glb" in capsys.readouterr().err
    bad = tmp_path / "heart.glb"
    bad.write_text("not a glb")
    assert main(["anatomy", "target", "--source", "hubmap", "--glb", str(bad), "--out", out]) != 0
    assert "--glb" in capsys.readouterr().err and not Path(out).exists()
    # a valid GLB without the heart's structures: the error names the one missing
    from test_hubmap_split import _glb, _sphere

    V, T = _sphere(1.0, n_theta=4, n_phi=6)
    _glb(tmp_path / "ball.glb", V, T.ravel(), {"name": "VH_M_ball"})
    assert (
        main(["anatomy", "target", "--source", "hubmap", "--glb", str(tmp_path / "ball.glb"), "--out", out])
        != 0
    )
    assert "left_ventricle" in capsys.readouterr().err


@pytest.mark.benchmark
@pytest.mark.skipif(not os.environ.get("HUBMAP_GLB"), reason="set HUBMAP_GLB to the VH_M_Heart.glb file")
def test_rebuild_from_the_glb():
    # about 3 min CPU (two builds; 178 s at load average 4.5): the stored files are what the
    # builder gives now
    from solver_service.anatomy.hubmap_target import hubmap_target

    for path, heart in ((HEART, "four-chamber"), (VENTRICLES, "biventricular")):
        stored, built = _load(path), hubmap_target(os.environ["HUBMAP_GLB"], heart=heart)
        for n in stored.names:
            np.testing.assert_allclose(built.vertices[n], stored.vertices[n], atol=1e-9)
            assert np.array_equal(built.triangles[n], stored.triangles[n])

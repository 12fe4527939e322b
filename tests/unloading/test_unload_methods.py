"""Unloading on the human-size LV template (physiology.md §4.2, §4.3).

- Fixed point (backward displacement): the unloaded reference, inflated forward to the EDP with a
  freshly assembled model, reproduces the target (loaded) geometry — every parameter, positions
  and derivatives — to 1e-4 relative (the method's tolerance; the check is independent of the
  iteration's own error because the model and the fibres are rebuilt from the written document).
- Klotz: the deflation reaches V0 = EDV (0.6 − 0.006 EDP) within 1e-4 with the wall volume kept
  within 1e-3 (mixed u–p incompressibility holds J = 1 weakly, §4.2); re-inflating the Klotz
  reference to the EDP gives an EDV whose error against the target EDV is reported (it measures
  the passive stiffness against Klotz's EDPVR, not a solver error, so it is printed, not bounded
  beyond being finite and of the right sign: the reference is smaller than the target).
"""

from __future__ import annotations

import numpy as np
import pytest

from shared.documents import document_files
from shared.documents.mesh_document import MeshDocument
from shared.physiology import fibres
from shared.templates.lv_ellipsoid import lv_ellipsoid
from solver_service.unloading.klotz import klotz_edpvr
from solver_service.unloading.unload import (
    cavity_volumes_ml,
    fixed_point_unload,
    inflate,
    klotz_unload,
    passive_model,
    wall_volume_mm3,
)

pytestmark = pytest.mark.benchmark  # minutes on the loaded 2-core machine (FE solves)

EDP = {"lv": 8.0}  # mmHg


@pytest.fixture(scope="module")
def lv():
    return fibres.with_template_fibres(lv_ellipsoid(4, 2, 1, size="human"))


def test_fixed_point_reinflation_reproduces_target(lv, tmp_path):
    ref, note = fixed_point_unload(lv, EDP, tol=1e-4, max_iterations=10)
    assert note["converged"], note["errors"]
    assert note["errors"][-1] < 1e-4
    assert cavity_volumes_ml(ref)["lv"] < cavity_volumes_ml(lv)["lv"]
    # independent check: written, read back, a new model, a new inflation
    path = tmp_path / "unloaded.npz"
    document_files.save(ref.to_dict(), path)
    back = MeshDocument.from_dict(document_files.load(path))
    model = passive_model(back, ("lv",))
    x, info = inflate(model, EDP)
    loaded = model.deformed_parameters(x)
    err = np.linalg.norm(loaded - lv.parameters) / np.linalg.norm(lv.parameters)
    assert err < 1e-4
    v_t = cavity_volumes_ml(lv)["lv"]
    assert abs(info["volumes_ml"]["lv"] - v_t) / v_t < 1e-3
    print(
        f"fixed point: {note['iterations']} iterations, errors {note['errors']}, re-inflation error {err:.2e}"
    )


def test_klotz_reaches_v0_and_keeps_wall_volume(lv):
    v = cavity_volumes_ml(lv)["lv"]
    ref, note = klotz_unload(lv, {"lv": v}, EDP, steps=16)  # 4 or 8 steps stall past 25 % here
    v0 = klotz_edpvr(v, EDP["lv"]).v0
    assert note["v0_ml"]["lv"] == pytest.approx(v0)
    assert abs(cavity_volumes_ml(ref)["lv"] - v0) / v0 < 1e-4
    assert note["volume_error"]["lv"] < 1e-4
    assert abs(wall_volume_mm3(ref) - wall_volume_mm3(lv)) / wall_volume_mm3(lv) < 1e-3
    assert note["pressure_at_v0_mmhg"]["lv"] < 0  # suction holds the wall at V0
    model = passive_model(ref, ("lv",))
    _, info = inflate(model, EDP)
    edv = info["volumes_ml"]["lv"]
    print(
        f"Klotz: V0 {v0:.2f} mL, re-inflated EDV {edv:.2f} mL vs target {v:.2f} "
        f"({100 * (edv - v) / v:+.1f} %)"
    )
    assert np.isfinite(edv) and edv > v0


def test_unloading_check_returns_the_known_reference(lv):
    """The human LV template *is* a zero-pressure state: inflate it to 8 mmHg, unload by fixed point,
    and the cavity comes back (the same passive law both ways; 1e-4 on the parameters gives < 0.5 %);
    Klotz's V0 of the same ED state is the empirical estimate, reported beside it."""
    from solver_service.unloading.unload import unloading_check

    chk = unloading_check(lv, EDP, beat_edv_ml={"lv": 80.0})
    r = chk["chambers"]["lv"]
    assert chk["fixed_point"]["converged"]
    assert r["reference_ml"] == pytest.approx(cavity_volumes_ml(lv)["lv"])
    assert r["fixed_point_ml"] == pytest.approx(r["reference_ml"], rel=5e-3)
    assert r["passive_edv_ml"] > r["reference_ml"]
    assert r["klotz_passive_ml"] == pytest.approx(klotz_edpvr(r["passive_edv_ml"], 8.0).v0)
    assert r["klotz_beat_ml"] == pytest.approx(80.0 * (0.6 - 0.006 * 8.0))
    assert r["paper_ml"] == 49.0

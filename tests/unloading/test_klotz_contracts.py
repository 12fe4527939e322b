"""Klotz unloading and the reproduction's unloading entry point on the coarsest LV (physiology.md
§4.2), fast enough for the default suite (the human-size checks are benchmark-marked in
test_unload_methods.py).

Klotz: V0 = EDV·(0.6 − 0.006·EDP) in closed form; the deflated reference must enclose V0 (measured
again from the written document, in mL), keep the wall volume (mixed u–p holds J = 1 weakly) and
need suction at V0 (a deflated passive LV pulls back). The report is read by the CLI and the
reproduction, so its fields are part of the contract too.
"""

from __future__ import annotations

import pytest
from threadpoolctl import threadpool_limits

from shared.documents.errors import DocumentError
from shared.documents.mesh_document import MeshDocument
from shared.physiology import fibres
from shared.templates.lv_ellipsoid import lv_ellipsoid
from solver_service.unloading.unload import (
    DEFAULT_EDP_MMHG,
    cavity_volumes_ml,
    klotz_unload,
    unload_for_reproduction,
)


@pytest.fixture(scope="module")
def lv():
    return fibres.with_template_fibres(lv_ellipsoid(4, 2, 1, size="human"))


def test_klotz_deflates_to_v0_with_the_wall_kept(lv):
    edv = cavity_volumes_ml(lv)["lv"]
    lines: list[str] = []
    with threadpool_limits(limits=1):
        ref, note = klotz_unload(lv, {"lv": edv}, {"lv": 8.0}, log=lines.append)
    v0 = edv * (0.6 - 0.006 * 8.0)
    assert note["method"] == "klotz" and note["steps"] == 8
    assert note["edv_ml"] == {"lv": edv} and note["edp_mmhg"] == {"lv": 8.0}
    assert note["v0_ml"]["lv"] == pytest.approx(v0, rel=1e-14)
    written = MeshDocument.from_dict(ref.to_dict())
    measured = cavity_volumes_ml(written)["lv"]
    # the deflation's tolerance, 1e-4 of V0, measured independently on the written reference
    assert measured == pytest.approx(v0, rel=1e-4)
    assert note["reached_ml"]["lv"] == pytest.approx(measured, rel=1e-9)
    assert note["volume_error"]["lv"] < 1e-4
    assert abs(note["wall_volume_change"]) < 1e-3
    assert note["pressure_at_v0_mmhg"]["lv"] < 0.0
    assert note["newton_iterations"] >= 8 and note["wall_s"] > 0.0
    assert written.metadata["unloading"]["method"] == "klotz"
    assert written.metadata["unloading"]["fibres"] == "nodal frames of the loaded mesh kept"
    assert lines and all("% of the way to V0" in line for line in lines)
    assert lines[-1].startswith("klotz deflation: 100 % of the way to V0")


def test_the_reproduction_unloads_at_the_assumed_edp(lv):
    lines: list[str] = []
    with threadpool_limits(limits=1):
        ref, note = unload_for_reproduction(lv, "fixed-point", log=lines.append)
    assert DEFAULT_EDP_MMHG == {"lv": 9.0, "rv": 5.0}  # physiology.md §4.2 step 1: LV 8-10, RV 4-6
    assert note["method"] == "fixed-point" and note["converged"]
    assert note["edp_mmhg"] == {"lv": 9.0}
    assert note["volumes_ml"] == {"lv_unloaded_ml": pytest.approx(cavity_volumes_ml(ref)["lv"], rel=1e-12)}
    assert note["volumes_ml"]["lv_unloaded_ml"] < cavity_volumes_ml(lv)["lv"]
    assert any(line.startswith("fixed point: iteration 0") and " mL" in line for line in lines)
    with pytest.raises(DocumentError) as exc:
        unload_for_reproduction(lv, "guess")
    assert exc.value.path == "unload"

"""``reproduce jafari2019 --anatomy human`` on the four-chamber heart: what it runs on, no solve.

The run itself (one beat of both cases, minutes) is ``tests/reproduction/test_human_anatomy_quick.py``
(benchmark). Here, cheaply: the default reference (the stored fit scaled to a 49.8 mL LV) and the
unloading choices (``--unload`` takes the stored shape as the end-diastolic one and unloads all four
chambers by the fixed point, the atria at their ventricle's EDP), and the quick run's request on the
human four-chamber mesh builds and validates, with its four FE chambers, the valve plane held, a
10-20 % infarct inside the LV wall and every material point the metrics need.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from shared.documents.errors import DocumentError
from shared.documents.simulation_request import SimulationRequest
from shared.documents.valve_plane import valve_plane_face_set
from shared.templates.anatomical import anatomical
from solver_service.reproduction import human_heart, jafari2019
from solver_service.reproduction.metrics import distances, material_points
from solver_service.reproduction.protocol import INFARCT_SET, jafari_request, with_element_set
from solver_service.reproduction.validation_metrics import landmarks
from solver_service.unloading.unload import (
    DEFAULT_EDP_MMHG,
    cavity_volumes_ml,
    reproduction_edp_mmhg,
    unload_for_reproduction,
)


def _opts(**kw) -> jafari2019.Options:
    return jafari2019.Options(out=Path("unused"), mesh="four-chamber", anatomy="human", quick=True, **kw)


def test_default_run_and_the_unloading_choices():
    opts = _opts()
    # the default: human_heart.HUMAN_FOUR_CHAMBER_UNLOAD (none today: neither unloading converges on
    # this template, docs/human-four-chamber.md), so the scaled fit, as on the biventricular heart
    assert jafari2019.unload_of(opts) == human_heart.HUMAN_FOUR_CHAMBER_UNLOAD
    assert jafari2019.geometry_of(opts) == ("ed" if human_heart.HUMAN_FOUR_CHAMBER_UNLOAD else "unloaded")
    assert jafari2019.unload_of(_opts(unload="fixed-point")) == "fixed-point"
    assert jafari2019.geometry_of(_opts(unload="fixed-point")) == "ed"
    # an explicit choice wins: the scaled template, the stored size as given, another method
    assert jafari2019.unload_of(_opts(geometry="unloaded")) is None
    assert jafari2019.geometry_of(_opts(geometry="unloaded")) == "unloaded"
    assert jafari2019.unload_of(_opts(geometry="ed")) is None
    assert jafari2019.unload_of(_opts(unload="none")) is None
    assert jafari2019.unload_of(_opts(unload="klotz")) == "klotz"
    assert jafari2019.unload_of(_opts(reference=Path("ref.npz"))) is None
    # the idealised hearts and the human biventricular one keep their defaults (no unloading)
    assert jafari2019.unload_of(replace(opts, anatomy="idealised")) is None
    assert jafari2019.unload_of(replace(opts, mesh="biventricular")) is None
    assert jafari2019.unload_of(replace(opts, anatomy="idealised", unload="klotz")) == "klotz"


def test_unloading_pressures_of_the_four_chamber_heart():
    mesh = jafari2019.heart_mesh("four-chamber", "coarse", "ed", "human")
    # the fixed point unloads all four FE chambers: the atria at their ventricle's EDP (the AV
    # valves are open at end diastole); Klotz's law is a ventricle's, so it deflates LV and RV
    lv, rv = DEFAULT_EDP_MMHG["lv"], DEFAULT_EDP_MMHG["rv"]
    assert reproduction_edp_mmhg(mesh, "fixed-point") == {"lv": lv, "rv": rv, "la": lv, "ra": rv}
    assert reproduction_edp_mmhg(mesh, "klotz") == {"lv": lv, "rv": rv}
    # the biventricular heart has no FE atria: the ventricles alone either way
    bi = jafari2019.heart_mesh("biventricular", "coarse", "ed", "human")
    assert reproduction_edp_mmhg(bi, "fixed-point") == {"lv": lv, "rv": rv}
    with pytest.raises(DocumentError, match="unload"):
        unload_for_reproduction(mesh, "backwards")


def test_quick_request_on_the_human_four_chamber_mesh_builds_and_validates():
    opts = _opts()
    stored = anatomical("four-chamber", "human")
    mesh = jafari2019.heart_mesh("four-chamber", "coarse", jafari2019.geometry_of(opts), "human")
    assert mesh.n_elements == stored.n_elements
    # the default reference: the stored shape scaled about the base plane to a 49.8 mL LV cavity
    # (a uniform scale, so every element value times s: the subdivision is linear in the nodes)
    s = (human_heart.HUMAN_UNLOADED_LV_ML / cavity_volumes_ml(stored)["lv"]) ** (1.0 / 3.0)
    np.testing.assert_allclose(mesh.element_values(), s * stored.element_values(), rtol=0, atol=1e-9)
    assert mesh.node_fields["fibre_frame"].shape[0] == mesh.n_nodes
    region = jafari2019.infarct_region(mesh, opts)
    # the grown infarct: inside the LV wall (the AHA sets' union), 10-20 % of its volume
    assert 0.10 < region.fraction < 0.20
    assert set(region.elements.tolist()) <= set(mesh.element_sets["LV"].tolist())
    assert set(region.elements.tolist()) & set(mesh.element_sets["apical_anterior"].tolist())
    mesh = with_element_set(mesh, INFARCT_SET, region.elements)
    beats = 1  # --quick
    for label, infarct in (("healthy", None), ("infarct", INFARCT_SET)):
        req = jafari_request(mesh, beats=beats, infarct_set=infarct, fit=opts.fit, label=label)
        SimulationRequest.from_dict(req)  # validated as the worker does
        (fixed,) = req["constraints"]
        assert fixed["face_set"] == valve_plane_face_set(mesh) and fixed["components"] == [0, 1, 2]
        assert set(req["mesh"]["cavities"]) == {"lv", "rv", "la", "ra"}
        assert req["beat"]["beats"] == 1
    # every metric's material point exists on this template (apex-base, the LV and RV diameters,
    # the RV basal ratio; the atrium-apex distance's LA roof), and lies where it should
    points = landmarks(mesh)
    for name in (
        "apex_epi",
        "lv_septal_mid",
        "lv_lateral_mid",
        "rv_septal_mid",
        "rv_free_mid",
        "rv_septal_basal",
        "rv_free_basal",
        "la_roof",
    ):
        assert name in points, name
    d = distances(mesh, material_points(mesh), mesh.parameters)
    # apex to the mitral centroid: the LV's long axis, 60-120 mm (the ED-sized fit's, scaled by s ~ 0.72)
    assert 60.0 < d["apex_base"] < 120.0
    assert 0.0 < d["rv_basal"] < d["apex_base"] and 0.0 < d["lv_septum_lateral"] < d["apex_base"]
    assert points["la_roof"].reference[2] > 0.0 > points["apex_epi"].reference[2]  # base at z = 0


def test_human_resolution_refused_by_the_library_before_any_solve(tmp_path):
    opts = replace(_opts(), out=tmp_path / "o", resolution="refined")
    with pytest.raises(DocumentError, match="four-chamber template has one resolution"):
        jafari2019.reproduce(opts)
    assert not (tmp_path / "o" / "provenance.json").exists()


def test_unloaded_geometry_scales_the_four_chamber_heart():
    """--geometry unloaded: the stored shape scaled about the base plane to a 49.8 mL LV."""
    ed = anatomical("four-chamber", "human")
    mesh = jafari2019.heart_mesh("four-chamber", "coarse", "unloaded", "human")
    s = mesh.metadata["anatomy"]["scale"]
    v, v_ed = cavity_volumes_ml(mesh), cavity_volumes_ml(ed)
    assert v["lv"] == pytest.approx(human_heart.HUMAN_UNLOADED_LV_ML, rel=1e-12)
    for c in ("rv", "la", "ra"):  # a uniform scale: every cavity by s**3 (round-off)
        assert v[c] / v_ed[c] == pytest.approx(s**3, rel=1e-10)


def test_the_default_run_is_the_human_heart_with_the_strict_stop_rule():
    """``reproduce jafari2019``'s defaults: the four-chamber mesh on the human template, stopped on
    the strict steady state; ``--anatomy idealised`` and the biventricular mesh keep today's run."""
    unused = Path("unused")
    assert jafari2019.Options(out=unused).anatomy == "human"
    assert jafari2019.Options(out=unused, mesh="biventricular").anatomy == "idealised"
    assert jafari2019.Options(out=unused, anatomy="idealised").anatomy == "idealised"
    # the stop rule: the human four-chamber heart's strict steady state unless one is given; the
    # idealised hearts (and the human biventricular one, never run to periodic) the EDV rule alone
    pct = human_heart.HUMAN_FOUR_CHAMBER_STEADY_STATE_PCT
    assert human_heart.steady_state_pct_of(_opts()) == pct == 1.0
    assert human_heart.steady_state_pct_of(_opts(steady_state_pct=0.5)) == 0.5
    assert human_heart.steady_state_pct_of(jafari2019.Options(out=unused, anatomy="idealised")) is None
    bi_human = jafari2019.Options(out=unused, mesh="biventricular", anatomy="human")
    assert human_heart.steady_state_pct_of(bi_human) is None
    # both cases' requests carry it, beside the EDV rule's 1 mL; the idealised run's requests have
    # no such field, as before this default. The stop rule is the options', not the mesh's: a
    # cheap mesh shows the plumbing.
    from solver_service.reproduction.jafari_cases import case_requests

    mesh = jafari2019.heart_mesh("biventricular", "draft", "unloaded")
    mesh = with_element_set(mesh, INFARCT_SET, mesh.element_sets["LV"][:3])
    for opts, want in ((_opts(), pct), (_opts(steady_state_pct=0.5), 0.5)):
        for req in case_requests(mesh, opts, 7).values():
            assert req["beat"]["steady_state_pct"] == want and req["beat"]["steady_state_ml"] == 1.0
    for req in case_requests(mesh, jafari2019.Options(out=unused, anatomy="idealised"), 7).values():
        assert "steady_state_pct" not in req["beat"] and req["beat"]["steady_state_ml"] == 1.0


def test_the_unloading_check_is_off_by_default_on_the_human_four_chamber_heart_only():
    """``unloading_check`` None is the anatomy's default: off on the human four-chamber heart
    (its fixed point misses the tolerance there and outlasts the cases), on elsewhere; a given
    value wins, and the CLI's ``--unloading-check`` / ``--no-unloading-check`` give it."""
    import argparse

    from solver_service.commands import reproduce

    unused = Path("unused")
    assert human_heart.HUMAN_FOUR_CHAMBER_UNLOADING_CHECK is False
    assert jafari2019.Options(out=unused).unloading_check is False
    assert jafari2019.Options(out=unused, anatomy="idealised").unloading_check is True
    assert jafari2019.Options(out=unused, mesh="biventricular").unloading_check is True
    assert jafari2019.Options(out=unused, mesh="biventricular", anatomy="human").unloading_check is True
    assert jafari2019.Options(out=unused, unloading_check=True).unloading_check is True
    assert jafari2019.Options(out=unused, anatomy="idealised", unloading_check=False).unloading_check is False
    parser = argparse.ArgumentParser()
    reproduce.register(parser.add_subparsers())
    base = ["reproduce", "jafari2019", "--out", "x"]
    assert parser.parse_args(base).unloading_check is None
    assert parser.parse_args([*base, "--unloading-check"]).unloading_check is True
    assert parser.parse_args([*base, "--no-unloading-check"]).unloading_check is False

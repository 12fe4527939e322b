"""The paper's validation metrics (:mod:`solver_service.reproduction.validation_metrics`) on prescribed
deformations with closed-form answers, and their outputs.

A Hermite field is linear in its global parameters, so applying a linear map A to every parameter
row (positions and derivatives alike) maps every material point x(ξ) to A x(ξ) exactly: the
distances below are then known in closed form from the reference landmark positions, to
round-off (rel 1e-12: a few hundred flops of O(100 mm) values).
"""

from __future__ import annotations

import csv
from types import SimpleNamespace

import numpy as np
import pytest

from solver_service.reproduction import report, validation_report
from solver_service.reproduction.jafari2019 import heart_mesh
from solver_service.reproduction.validation_metrics import (
    NORMAL_APEX_BASE_ES_ED,
    Histories,
    beat_histories,
    distance_series,
    landmark_positions,
    landmarks,
    reference_apex_base,
    rms_pct,
    summary,
)


@pytest.fixture(scope="module")
def biv():
    return heart_mesh("biventricular", "draft", "unloaded")


@pytest.fixture(scope="module")
def four():
    return heart_mesh("four-chamber", "coarse", "unloaded")


def _axial(mesh, s):
    """Parameters of the state z -> s z (x, y kept) for each s: (S, P, 3)."""
    return np.stack([mesh.parameters * np.array([1.0, 1.0, si]) for si in s])


def _solution(mesh, s, v, T=0.8):
    """A beat-protocol solution document of prescribed states (axial scaling s, LV volume v)."""
    t = np.linspace(0.0, T, len(s))
    return SimpleNamespace(
        beat={"beats": [{"t_start": 0.0, "t_end": T}], "chambers": {"lv": "lv"}},
        time=t,
        cavity_volumes={"lv": np.asarray(v, dtype=float)},
        parameters=_axial(mesh, s),
    )


def test_landmarks_of_both_templates(biv, four):
    assert {"apex_epi", "mitral_nodes", "lv_septal_mid", "rv_free_basal"} <= set(landmarks(biv))
    assert "la_roof" not in landmarks(biv)  # the biventricular mesh has no FE atrium
    pts = landmarks(four)
    assert "la_roof" in pts
    # the LA roof stands above the AV plane (z = base_z 14 mm), the apex below it
    assert pts["la_roof"].reference[2] > 14.0 > pts["apex_epi"].reference[2]


@pytest.mark.parametrize("which", ["biv", "four"])
def test_axial_scaling_gives_the_closed_form_distances(which, request):
    mesh = request.getfixturevalue(which)
    pts = landmarks(mesh)
    s = np.array([1.0, 0.95, 0.85, 0.9, 1.02])
    pos0 = landmark_positions(mesh, pts, mesh.parameters)
    got = distance_series(landmark_positions(mesh, pts, _axial(mesh, s)))
    pairs = {
        "apex_base": ("apex_epi", "mitral_centroid"),
        "atrium_apex": ("la_roof", "apex_epi"),
        "lv_septum_lateral": ("lv_septal_mid", "lv_lateral_mid"),
        "rv_septum_freewall": ("rv_septal_mid", "rv_free_mid"),
        "rv_basal": ("rv_septal_basal", "rv_free_basal"),
    }
    expect_keys = set(pairs) - ({"atrium_apex"} if which == "biv" else set())
    assert set(got) == expect_keys
    for k in got:
        a, b = pairs[k]
        dx = (pos0[a] - pos0[b])[0]
        exact = np.sqrt(dx[0] ** 2 + dx[1] ** 2 + (s * dx[2]) ** 2)
        assert got[k] == pytest.approx(exact, rel=1e-12), k
    # the long axis: the apex lies on it to within the 13 x 13 sampling of the epicardium, so the
    # apex-base ratio is the axial scale to within that offset's share (|dx_perp| / d)^2 / 2
    d_ab = got["apex_base"]
    assert d_ab / d_ab[0] == pytest.approx(s, rel=2e-3)


def test_beat_histories_pick_ed_es_and_normalise(biv):
    """Axial shortening to 0.85 at the smallest LV volume: apex-base ES/ED, its normalised curve,
    and the reference curve against itself."""
    n = 41
    ph = np.linspace(0.0, 2 * np.pi, n)
    v = 90.0 - 30.0 * 0.5 * (1 - np.cos(ph))  # ED at t = 0 (and T), ES at T/2
    s = 1.0 - 0.15 * (90.0 - v) / 30.0  # the long axis shortens with the volume
    h = beat_histories(biv, _solution(biv, s, v), 0)
    assert (h.i_ed, h.i_es) == (0, n // 2)
    pts = landmarks(biv)
    pos0 = landmark_positions(biv, pts, biv.parameters)
    dx = (pos0["apex_epi"] - pos0["mitral_centroid"])[0]
    exact = np.sqrt(dx[0] ** 2 + dx[1] ** 2 + (s * dx[2]) ** 2)
    assert h.normalised("apex_base") == pytest.approx(exact / exact[0], rel=1e-12)
    row = summary(h)["apex_base"]
    assert row["ratio"] == pytest.approx(exact[n // 2] / exact[0], rel=1e-12)
    assert row["ratio_kind"] == "ES/ED" and summary(h)["rv_basal"]["ratio_kind"] == "ED/ES"
    # the reference curve has the normal-adult amplitude on this volume curve: our curve is the
    # same shape with amplitude 0.15 (to the apex offset) instead of 0.163, so the RMS is about
    # 1.3 % x RMS of the volume shape ((1 - cos)/2: sqrt(3/8) = 0.612) = 0.80 %
    ref = reference_apex_base(v)
    assert ref[0] == 1.0 and ref[n // 2] == pytest.approx(NORMAL_APEX_BASE_ES_ED, rel=1e-14)
    shape = (90.0 - v) / 30.0
    assert row["rms_vs_reference_pct"] == pytest.approx(
        rms_pct(1 - (1 - row["ratio"]) * shape, ref), rel=5e-3
    )


def test_rms_pct_closed_form():
    a = np.linspace(0.8, 1.0, 11)
    assert rms_pct(a, a) == 0.0
    assert rms_pct(a, a + 0.01) == pytest.approx(1.0, rel=1e-12)  # a uniform 1 % offset


def test_validation_outputs_beside_the_paper(biv, tmp_path):
    n = 21
    ph = np.linspace(0.0, 2 * np.pi, n)
    v = 90.0 - 30.0 * 0.5 * (1 - np.cos(ph))
    hist = {
        "healthy": beat_histories(biv, _solution(biv, 1.0 - 0.15 * (90.0 - v) / 30.0, v), 0),
        "infarct": beat_histories(biv, _solution(biv, 1.0 - 0.10 * (90.0 - v) / 30.0, v), 0),
    }
    text = validation_report.write_validation(
        hist, tmp_path / "v.md", tmp_path / "h.csv", tmp_path / "v.png", "prescribed states"
    )
    assert "1.62" in text and "1.45 +- 0.13" in text and "0.837" in text and "1.5 (vs Kaggle MRI)" in text
    assert (tmp_path / "v.png").stat().st_size > 0
    rows = list(csv.DictReader((tmp_path / "h.csv").open()))
    assert len(rows) == 2 * n and float(rows[0]["apex_base_norm"]) == 1.0
    assert "atrium_apex_mm" not in rows[0]  # no FE atrium on the biventricular mesh
    sums = {c: summary(h) for c, h in hist.items()}
    metrics = {"healthy": {"apex_base": {**sums["healthy"]["apex_base"], "t_ed_s": 0.0, "t_es_s": 0.4}}}
    report.write_metrics_csv(metrics, tmp_path / "metrics.csv", sums)
    got = list(csv.DictReader((tmp_path / "metrics.csv").open()))
    keyed = {(r["case"], r["metric"]): r for r in got}
    assert ("infarct", "rv_basal") in keyed and keyed[("healthy", "apex_base")]["t_es_s"] == "0.4"
    assert float(keyed[("healthy", "apex_base")]["ratio"]) == pytest.approx(
        sums["healthy"]["apex_base"]["ratio"]
    )
    assert keyed[("healthy", "rv_basal")]["paper"] == "ED/ES 1.62"
    assert float(keyed[("infarct", "apex_base")]["rms_vs_reference_pct"]) >= 0


def test_histories_dataclass_normalises_at_ed():
    h = Histories(np.zeros(3), np.array([1.0, 3.0, 2.0]), {"x": np.array([2.0, 4.0, 1.0])}, 1, 0)
    assert h.normalised("x").tolist() == [0.5, 1.0, 0.25]

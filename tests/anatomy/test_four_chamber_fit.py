"""The human four-chamber fit's pieces: rims as rings, the thin-plate warp, the start, the CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from solver_service.anatomy import four_chamber_fit
from solver_service.anatomy.four_chamber_fit import (
    Ring,
    atrial_twist,
    layout_landmarks,
    rim_loops,
    thin_plate_warp,
)


def _tube(n: int = 16, rows: int = 4) -> np.ndarray:
    """Triangles of an open cylinder: n vertices round, rows + 1 rings, two open rims."""
    i = np.arange(n)
    tris = []
    for r in range(rows):
        a, b = r * n + i, r * n + (i + 1) % n
        tris += [np.stack([a, b, a + n], 1), np.stack([b, b + n, a + n], 1)]
    return np.vstack(tris)


def test_rim_loops_of_an_open_tube_are_its_two_end_rings():
    loops = rim_loops(_tube())
    assert len(loops) == 2
    np.testing.assert_array_equal(loops[0], np.arange(16))
    np.testing.assert_array_equal(loops[1], np.arange(64, 80))


def test_thin_plate_warp_is_exact_at_landmarks_and_for_affine_maps():
    rng = np.random.default_rng(3)
    S = rng.normal(size=(20, 3)) * 30.0
    D = rng.normal(size=(20, 3)) * 5.0
    np.testing.assert_allclose(thin_plate_warp(S, D, S), D, atol=1e-9)  # interpolates
    # an affine displacement is reproduced everywhere (the spline's affine part), bending none
    M = np.array([[0.1, -0.2, 0.05], [0.3, 0.0, 0.1], [-0.1, 0.2, -0.05]])
    t = np.array([1.0, -2.0, 3.0])
    X = rng.normal(size=(50, 3)) * 40.0
    np.testing.assert_allclose(thin_plate_warp(S, S @ M.T + t, X), X @ M.T + t, atol=1e-8)


def test_atrial_twist_turns_only_above_the_av_plane_by_a_smoothstep():
    """Below z = 0 nothing moves; above ``height`` every point is turned by the full angle about
    z; between, by the smoothstep's fraction (1/2 at half the height); z and the distance from
    the axis are kept everywhere."""
    rng = np.random.default_rng(5)
    P = rng.normal(size=(200, 3)) * 30.0
    Q = atrial_twist(P, -40.0, 60.0)
    np.testing.assert_array_equal(Q[P[:, 2] <= 0], P[P[:, 2] <= 0])
    np.testing.assert_allclose(Q[:, 2], P[:, 2], atol=0)
    np.testing.assert_allclose(np.hypot(Q[:, 0], Q[:, 1]), np.hypot(P[:, 0], P[:, 1]), rtol=1e-12)
    turn = np.degrees(np.angle((Q[:, 0] + 1j * Q[:, 1]) / (P[:, 0] + 1j * P[:, 1])))
    np.testing.assert_allclose(turn[P[:, 2] >= 60.0], -40.0, atol=1e-9)
    half = atrial_twist(np.array([[10.0, 0.0, 30.0]]), -40.0, 60.0)[0]
    assert abs(np.degrees(np.arctan2(half[1], half[0])) + 20.0) < 1e-9


# nodes 0..3 a unit square round the origin, 4..7 one round (0, -2) (7 lifted by 1), 8 on no ring
_NINE = np.array(
    [
        [1, 0, 0],
        [-1, 0, 0],
        [0, 1, 0],
        [0, -1, 0],
        [0, -3, 0],
        [1, -2, 0],
        [-1, -2, 0],
        [0, -1, 1],
        [5, 5, 5],
    ],
    dtype=float,
)


def _two_ring_landmarks(monkeypatch, aortic_ids):
    """layout_landmarks on a 9-node layout: the mitral ring nodes 2, 0, 3, 1 (unit square round
    the origin, given out of id order), the aortic ring ``aortic_ids``; the target's mitral ring
    at (10, 0) radius 2, its aortic at (0, 20) radius 1 (centres' z dropped). The target's ring
    finder and the atria's and held landmarks are left out (``_with_atria_and_held`` replaced by
    the bare stack), so the landmarks are the rings' alone. Returns (S, S + D)."""
    control = SimpleNamespace(
        nodes=_NINE,
        node_sets={"mitral_annulus": np.array([2, 0, 3, 1]), "aortic_orifice": np.array(aortic_ids)},
    )
    z = np.zeros(3)
    rings = {
        "mitral": Ring(np.array([10.0, 0.0, 5.0]), 2.0, z, np.zeros((0, 3))),
        "aortic": Ring(np.array([0.0, 20.0, -3.0]), 1.0, z, np.zeros((0, 3))),
    }
    monkeypatch.setattr(four_chamber_fit, "orifice_rings", lambda target: rings)
    monkeypatch.setattr(
        four_chamber_fit,
        "_with_atria_and_held",
        lambda c, t, src, dst: (np.vstack(src), np.vstack(dst) - np.vstack(src)),
    )
    S, D = layout_landmarks(control, None, ("mitral", "aortic"))
    return S, S + D


def test_layout_landmarks_put_a_node_on_two_rings_at_the_mean_of_its_places(monkeypatch):
    """Aortic ring 3, 4, 5, 6 (centre (0, -2), mean radius 1 in the plane) shares node 3 with the
    mitral ring. The mitral ring maps x -> (10, 0, z) + 2 (x, y, 0), the aortic x -> x + (0, 22, 0):
    node 3 (0, -1, 0) goes to (10, -2, 0) by one and to (0, 21, 0) by the other, so to their mean
    (5, 9.5, 0); each other node to its one place. All values are dyadic: exact."""
    S, places = _two_ring_landmarks(monkeypatch, [3, 4, 5, 6])
    np.testing.assert_array_equal(S, _NINE[:7])  # one landmark per node, in id order
    expect = np.array(
        [[12, 0, 0], [8, 0, 0], [10, 2, 0], [5, 9.5, 0], [0, 19, 0], [1, 20, 0], [-1, 20, 0]], dtype=float
    )
    np.testing.assert_array_equal(places, expect)


def test_layout_landmarks_without_a_shared_node_are_in_ring_order(monkeypatch):
    """With no node on two rings the landmarks are each ring's nodes in its set's order, mitral
    then aortic (as before the mean was added; the stored fit's start depends on it bit for bit):
    aortic ring 4, 5, 6, 7 (centre (0, -2, 1/4), each node 1 from it in the plane) goes by
    x -> x + (0, 22, 0), z kept."""
    S, places = _two_ring_landmarks(monkeypatch, [4, 5, 6, 7])
    order = [2, 0, 3, 1, 4, 5, 6, 7]
    np.testing.assert_array_equal(S, _NINE[order])
    expect = np.array(
        [[10, 2, 0], [12, 0, 0], [10, -2, 0], [8, 0, 0], [0, 19, 0], [1, 20, 0], [-1, 20, 0], [0, 21, 1]],
        dtype=float,
    )
    np.testing.assert_array_equal(places, expect)


@pytest.mark.slow
def test_orifices_and_the_start_on_the_human_target():
    """The scaffold's rims, named by the rule, are the rings of its valves and veins: the LA's
    mitral rim is the LV's (the same vertices, to round-off), and each ring's size is in the
    adult range we state in docs/anatomy.md. The start's warp puts its mitral nodes on the
    target's mitral ring (centre and mean radius exactly: the spline interpolates) and inverts no
    element."""
    pytest.importorskip("scaffoldmaker")
    from shared.subdivision.derive import derive
    from solver_service.anatomy.four_chamber_fit import orifice_rings, start_control
    from solver_service.anatomy.scaffold_target import four_chamber_target

    tg = four_chamber_target()
    rings = orifice_rings(tg)
    assert set(rings) == {
        "mitral",
        "aortic",
        "tricuspid",
        "pulmonary",
        "svc",
        "ivc",
        "pv_1",
        "pv_2",
        "pv_3",
        "pv_4",
    }
    la_rims = [tg.vertices["la_endocardium"][loop] for loop in rim_loops(tg.triangles["la_endocardium"])]
    la_mitral = max(la_rims, key=len)
    assert np.linalg.norm(la_mitral.mean(axis=0) - rings["mitral"].centre) < 1.0
    assert 15.0 < rings["mitral"].radius < 22.0 and 15.0 < rings["tricuspid"].radius < 22.0
    assert 9.0 < rings["aortic"].radius < 15.0 and 9.0 < rings["pulmonary"].radius < 15.0
    assert all(3.0 < rings[f"pv_{i}"].radius < 8.0 for i in range(1, 5))
    assert rings["svc"].centre[2] > rings["ivc"].centre[2]
    start = start_control(tg)
    _, q = derive(start)
    assert q.ok
    m = start.nodes[start.node_sets["mitral_annulus"]]
    np.testing.assert_allclose(m.mean(axis=0), rings["mitral"].centre, atol=1e-6)
    assert abs(np.linalg.norm(m - m.mean(axis=0), axis=1).mean() - rings["mitral"].radius) < 1e-6


@pytest.mark.slow
def test_the_dome_start_is_valid_and_closer_to_the_ra():
    """The RA-as-dome layout's start (DOME_LAYOUT, DOME_TWIST) derives with every element at
    scaled Jacobian >= 0.2 (measured 0.218; at the sheet's wall options 0.054; at k 5
    0.239), and its RA starts closer to the target's RA, by the largest distance, than the
    sheet fit's start (measured 12.5 against 22.5 mm): the dome no longer covers the target's
    aortic root."""
    pytest.importorskip("scaffoldmaker")
    from shared.modelling.surface_target import surface_distances
    from shared.subdivision.derive import derive
    from solver_service.anatomy.four_chamber_fit import (
        CRISTA_LAYOUT,
        DOME_LAYOUT,
        DOME_TWIST,
        FINE_DOME_LAYOUT,
        LAYOUT_TWIST,
        SLOT_LAYOUT,
        SLOT_TWIST,
        layout_start,
        orifice_rings,
    )
    from solver_service.anatomy.scaffold_target import four_chamber_target

    tg = four_chamber_target()
    dome = layout_start(tg, twist=DOME_TWIST[0], twist_height=DOME_TWIST[1], **DOME_LAYOUT)
    sheet = layout_start(tg, twist=LAYOUT_TWIST[0], twist_height=LAYOUT_TWIST[1])
    d_doc, d_q = derive(dome)
    s_doc, _ = derive(sheet)
    assert d_q.ok and d_q.min_scaled_jacobian.min() >= 0.2
    # the dome at k 5 (FINE_DOME_LAYOUT; measured 0.239)
    fine = layout_start(tg, twist=DOME_TWIST[0], twist_height=DOME_TWIST[1], **FINE_DOME_LAYOUT)
    assert derive(fine)[1].min_scaled_jacobian.min() >= 0.2
    d = surface_distances(d_doc, tg, names=["ra_endocardium"])["ra_endocardium"]
    s = surface_distances(s_doc, tg, names=["ra_endocardium"])["ra_endocardium"]
    assert d["max"] < s["max"] - 3.0
    # the slot layout's start (SLOT_LAYOUT, SLOT_TWIST; measured 0.236), its warp putting the
    # aortic ring on the target's as well as the mitral: its centre 4.7 mm from the target's
    # (the k 4 dome's 30.8 mm; its pulmonary ring 34.7 mm from the target's, the slot's 16.0)
    slot = layout_start(tg, twist=SLOT_TWIST[0], twist_height=SLOT_TWIST[1], **SLOT_LAYOUT)
    assert derive(slot)[1].min_scaled_jacobian.min() >= 0.2
    # its crista variant (CRISTA_LAYOUT, the RA on 3 columns; measured 0.217, aortic ring 4.7 mm)
    crista = layout_start(tg, twist=SLOT_TWIST[0], twist_height=SLOT_TWIST[1], **CRISTA_LAYOUT)
    assert derive(crista)[1].min_scaled_jacobian.min() >= 0.2
    target = orifice_rings(tg)["aortic"].centre
    for layout, bound in ((slot, 7.0), (crista, 7.0), (dome, None)):
        gap = np.linalg.norm(layout.nodes[layout.node_sets["aortic_orifice"]].mean(axis=0) - target)
        assert gap < bound if bound else gap > 20.0, gap


def test_fit_refuses_a_target_without_the_atria(tmp_path):
    """`anatomy fit --heart four-chamber` on a biventricular-only target: one line, no traceback."""
    u = np.linspace(0.2, 3.0, 6)
    V = np.stack([np.cos(u), np.sin(u), u], 1)
    doc = {
        "format": "hermite-heart-surface-target",
        "version": 1,
        "vertices": {n: V.tolist() for n in ("lv_endocardium", "rv_endocardium", "epicardium")},
        "triangles": {n: [[0, 1, 2], [2, 3, 4]] for n in ("lv_endocardium", "rv_endocardium", "epicardium")},
    }
    path = tmp_path / "bv_only.json"
    path.write_text(json.dumps(doc))
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "solver_service",
            "anatomy",
            "fit",
            "--heart",
            "four-chamber",
            "--target",
            str(path),
            "--out",
            str(tmp_path / "x.json"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2, p.stderr
    assert "la_endocardium" in p.stderr and "Traceback" not in p.stderr

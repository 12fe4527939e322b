"""The wall split and the triangle tools behind the HuBMAP target, on solids with known sides.

Exact answers: a thick spherical shell and a thick cup (the shell cut open, a flat rim joining its
two sides) have known inner and outer faces; two boxes pressed together have a known interface;
a glTF file written here reads back to the triangles written. Each test takes well under a second.
"""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

from solver_service.anatomy.glb_reader import GlbError, read_glb
from solver_service.anatomy.wall_surfaces import (
    CONTACT,
    INNER,
    OUTER,
    cluster_decimate,
    face_frames,
    open_cavity_ml,
    wall_sides,
    weld,
)


def _sphere(
    r: float, n_theta: int = 24, n_phi: int = 48, top: float = np.pi
) -> tuple[np.ndarray, np.ndarray]:
    """A latitude-longitude sphere of radius r (outward triangles), polar angle 0..top (south pole
    at theta = 0, z = -r); top < pi leaves it open with a rim at theta = top."""
    theta = np.linspace(0.0, top, n_theta + 1)[1:]
    phi = np.linspace(0.0, 2 * np.pi, n_phi, endpoint=False)
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    ring = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), -np.cos(th)], axis=-1).reshape(-1, 3)
    V = np.vstack([[0.0, 0.0, -1.0], ring]) * r
    idx = 1 + np.arange(n_theta * n_phi).reshape(n_theta, n_phi)
    nxt = np.roll(idx, -1, axis=1)
    T = [np.stack([np.zeros(n_phi, dtype=int), nxt[0], idx[0]], axis=1)]
    for i in range(n_theta - 1):
        T.append(np.stack([idx[i], nxt[i], nxt[i + 1]], axis=1))
        T.append(np.stack([idx[i], nxt[i + 1], idx[i + 1]], axis=1))
    if top >= np.pi:  # close the north pole
        V = np.vstack([V[: 1 + (n_theta - 1) * n_phi], [[0.0, 0.0, r]]])
        T = T[:-2]
        last, pole = idx[n_theta - 2], V.shape[0] - 1
        T.append(np.stack([last, np.roll(last, -1), np.full(n_phi, pole)], axis=1))
    return V, np.vstack(T).astype(np.int64)


def _shell(r_in: float, r_out: float, top: float = np.pi) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A thick shell (closed) or cup (top < pi, a flat rim band joins the two sides); returns V, T
    and each face's true side (INNER, OUTER, or -1 on the rim)."""
    Vo, To = _sphere(r_out, top=top)
    Vi, Ti = _sphere(r_in, top=top)
    V = np.vstack([Vo, Vi])
    T = [To, Ti[:, ::-1] + Vo.shape[0]]  # the inner sphere faces the cavity: reversed
    side = [np.full(To.shape[0], OUTER), np.full(Ti.shape[0], INNER)]
    if top < np.pi:
        n_phi = 48
        ro = Vo.shape[0] - n_phi + np.arange(n_phi)  # the last ring of each sphere is its rim
        ri = Vo.shape[0] + Vi.shape[0] - n_phi + np.arange(n_phi)
        band = np.vstack(
            [
                np.stack([ro, ri, np.roll(ri, -1)], axis=1),
                np.stack([ro, np.roll(ri, -1), np.roll(ro, -1)], axis=1),
            ]
        )
        T.append(band)
        side.append(np.full(band.shape[0], -1))
    return V, np.vstack(T), np.concatenate(side)


def test_shell_sides_exact():
    V, T, truth = _shell(20.0, 30.0)
    c, n, _ = face_frames(V, T)
    assert np.all(np.einsum("ij,ij->i", n, c) * np.where(truth == OUTER, 1, -1) > 0)  # orientation
    assert np.array_equal(wall_sides(V, T), truth)


def test_cup_sides_exact():
    # a hemisphere-and-a-bit cup open at the top: both sides exact; the rim band (12 % of the
    # faces here, in a segmentation the few faces across a cut wall) is left to the test below
    V, T, truth = _shell(20.0, 30.0, top=0.6 * np.pi)
    labels = wall_sides(V, T)
    sides = truth >= 0
    assert np.array_equal(labels[sides], truth[sides])


def test_a_trabecula_faces_the_cavity():
    # a 4 mm ball inside the shell's cavity, part of the same solid (a detached trabecula): the
    # hull test alone calls the half of it that looks towards the near wall OUTER; its outward
    # rays all meet the shell's inner side, so every one of its faces is INNER
    V, T, truth = _shell(20.0, 30.0)
    Vb, Tb = _sphere(4.0, n_theta=8, n_phi=48)
    Vb = Vb + np.array([8.0, 0.0, 0.0])
    V = np.vstack([V, Vb])
    T = np.vstack([T, Tb + V.shape[0] - Vb.shape[0]])
    labels = wall_sides(V, T, min_patch=0.0)  # no patch flips: the ray rule alone
    assert np.array_equal(labels[: truth.size], truth)
    assert np.all(labels[truth.size :] == INNER)


def test_contact_faces_exact():
    # two 10 mm boxes, the second 0.5 mm above the first: the facing sides touch, nothing else
    # within the 1 mm contact distance; the 2 x 2 subdivided faces let the patch rule act
    def box(z0: float) -> tuple[np.ndarray, np.ndarray]:
        g = np.linspace(0.0, 10.0, 3)
        X, Y, Z = np.meshgrid(g, g, g + z0, indexing="ij")
        P = np.stack([X, Y, Z], axis=-1).reshape(-1, 3)
        from scipy.spatial import ConvexHull

        h = ConvexHull(P)  # the hull's facets of a grid box are its subdivided faces
        T = h.simplices.copy()
        c, n, _ = face_frames(P, T)
        flip = np.einsum("ij,ij->i", n, c - P.mean(axis=0)) < 0
        T[flip] = T[flip][:, ::-1]
        return P, T

    A, B = box(0.0), box(10.5)
    labels = wall_sides(*A, others=[B])
    c, _, _ = face_frames(*A)
    on_top = np.isclose(c[:, 2], 10.0)
    assert on_top.sum() > 0
    assert np.all(labels[on_top] == CONTACT) and np.all(labels[~on_top] == OUTER)


def test_decimation_keeps_the_sphere():
    # 2.5 mm cells on a 30 mm sphere: every vertex moves to a mean of points on the sphere, so it
    # lies inside it by at most the sagitta of a cell diagonal, (2.5 sqrt 3)^2 / (8 30) = 0.08 mm;
    # the volume (orientation kept) within 1 % of the undecimated polyhedron's
    V, T = _sphere(30.0, n_theta=80, n_phi=160)
    W, S = cluster_decimate(V, T, 2.5)
    assert W.shape[0] < V.shape[0] / 3
    r = np.linalg.norm(W, axis=1)
    assert r.max() <= 30.0 + 1e-9 and r.min() > 30.0 - 0.08
    assert open_cavity_ml(W, S) == pytest.approx(open_cavity_ml(V, T), rel=0.01)


def test_open_cavity_of_a_cup():
    # the inner sphere up to theta = pi/2 (a hemisphere, rim in the plane z = 0): the cone lid from
    # the rim's centroid is the flat disk, so the result is the polyhedral hemisphere's volume,
    # within 0.5 % of 2/3 pi r^3 at 24 x 48 facets (the chord error of a polygon, ~ 2 (pi/48)^2)
    V, T = _sphere(20.0, top=0.5 * np.pi)
    assert open_cavity_ml(V, T) == pytest.approx(2 / 3 * np.pi * 20.0**3 / 1000.0, rel=0.005)


def _glb(path, positions: np.ndarray, indices: np.ndarray, node: dict) -> None:
    """A minimal GLB: one mesh, positions interleaved with padding (stride 16), uint16 indices."""
    inter = np.zeros((positions.shape[0], 4), dtype="<f4")
    inter[:, :3] = positions
    vbytes, ibytes = inter.tobytes(), indices.astype("<u2").tobytes()
    ibytes += b"\0" * (-len(ibytes) % 4)
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"name": "root", "children": [1], "translation": [1.0, 2.0, 3.0]}, {**node, "mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": positions.shape[0], "type": "VEC3"},
            {"bufferView": 1, "componentType": 5123, "count": indices.size, "type": "SCALAR"},
        ],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": len(vbytes), "byteStride": 16},
            {"buffer": 0, "byteOffset": len(vbytes), "byteLength": len(ibytes)},
        ],
        "buffers": [{"byteLength": len(vbytes) + len(ibytes)}],
    }
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    body = vbytes + ibytes
    out = struct.pack("<I4s", len(js), b"JSON") + js + struct.pack("<I4s", len(body), b"BIN\0") + body
    path.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(out)) + out)


def test_glb_reads_back(tmp_path):
    V, T = _sphere(1.0, n_theta=4, n_phi=6)
    # the child turned 90 degrees about z (quaternion (0, 0, sin 45, cos 45)) and scaled by 2
    node = {"name": "VH_M_ball", "rotation": [0.0, 0.0, np.sqrt(0.5), np.sqrt(0.5)], "scale": [2.0, 2.0, 2.0]}
    _glb(tmp_path / "ball.glb", V, T.ravel(), node)
    meshes = read_glb(tmp_path / "ball.glb")
    W, S = meshes["VH_M_ball"]
    expect = np.stack([-2 * V[:, 1], 2 * V[:, 0], 2 * V[:, 2]], axis=1) + np.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(W, expect, atol=1e-6)  # float32 storage
    assert np.array_equal(S, T)
    U, R = weld(W, S)  # no duplicates to weld: the same faces
    assert U.shape == W.shape and R.shape == T.shape


def test_glb_errors(tmp_path):
    bad = tmp_path / "x.glb"
    bad.write_bytes(b"not a glb at all, just text")
    with pytest.raises(GlbError, match="magic"):
        read_glb(bad)

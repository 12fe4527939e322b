"""Preview surface and shape keys: each state's positions at its frame, also after save and reload.

The states are exact: an affine map x -> A x + b applied to the template's parameters
(positions A x + b, derivatives A d) through the document's own local-to-global map moves
every point of the Hermite surface to A x + b, so the expected vertex positions are the
affine image of the reference preview, computed independently of the sampler.
"""

from __future__ import annotations

import numpy as np
import pytest

from shared.documents.mesh_document import LABEL_CODE
from shared.templates import lv_ellipsoid

bpy = pytest.importorskip("bpy")


def affine_state(doc, A, b):
    par = doc.parameters @ A.T
    par[doc.parameter_label == LABEL_CODE["x"]] += b
    return par


def evaluated_positions(obj, frame):
    bpy.context.scene.frame_set(frame)
    dg = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(dg)
    mesh = ev.to_mesh()
    co = np.empty(3 * len(mesh.vertices), dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    ev.to_mesh_clear()
    return co.reshape(-1, 3)


@pytest.fixture(scope="module")
def lv():
    return lv_ellipsoid(8, 4, 1)


def test_sampler_matches_tessellation(addon, lv):
    from hermite_heart.display import tessellation_of
    from hermite_heart.state_sampler import StateSampler

    tess = tessellation_of(lv, 5)
    sampler = StateSampler.build(lv.element_map, tess.element, tess.xi)
    par = affine_state(lv, np.diag([1.1, 0.9, 1.2]), np.array([0.5, 0.0, -1.0]))
    expected = tess.positions(lv.element_values(par))
    # Same sums in another order: agreement to a few ulps of the 20 mm geometry.
    np.testing.assert_allclose(sampler.positions(par), expected, rtol=0, atol=1e-12)
    # The batched path (all states in one matrix product) rounds only to float32 at the end.
    many = sampler.positions_of_states(np.stack([lv.parameters, par]))
    assert many.dtype == np.float32 and many.shape == (2, tess.n_vertices, 3)
    np.testing.assert_allclose(
        many[1], expected, rtol=0, atol=2 * np.finfo(np.float32).eps * np.abs(expected).max()
    )


def test_shape_keys_play_states_at_their_frames_after_reload(addon, lv, tmp_path):
    from hermite_heart import display, playback

    obj = display.preview_object(lv, "lv.preview", resolution=3)
    ref = evaluated_positions(obj, 1).astype(np.float64)
    rng = np.random.default_rng(7)
    maps = [
        (np.eye(3) + 0.05 * k * rng.standard_normal((3, 3)), np.array([0.0, 0.0, 0.3 * k])) for k in range(4)
    ]
    states = [affine_state(lv, A, b) for A, b in maps]
    names = playback.load_states(obj, states, frame_start=10, frame_step=5)
    assert names == [f"state_{i:04d}" for i in range(4)]
    path = tmp_path / "beat.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    obj = bpy.data.objects["lv.preview"]
    scale = float(np.abs(ref).max())
    for i, (A, b) in enumerate(maps):
        got = evaluated_positions(obj, 10 + 5 * i)
        # float32 storage of both basis and key: a few float32 ulps of the ~20 mm extent.
        np.testing.assert_allclose(got, ref @ A.T + b, rtol=0, atol=8 * np.finfo(np.float32).eps * scale)
    # Half-way between two keyed frames the mesh is the average of the two states.
    got = evaluated_positions(obj, 12)  # 2/5 of the way from state 0 to state 1
    want = 0.6 * (ref @ maps[0][0].T + maps[0][1]) + 0.4 * (ref @ maps[1][0].T + maps[1][1])
    np.testing.assert_allclose(got, want, rtol=0, atol=16 * np.finfo(np.float32).eps * scale)
    assert (bpy.context.scene.frame_start, bpy.context.scene.frame_end) == (10, 25)


def test_reloading_states_replaces_the_old_keys(addon, lv):
    from hermite_heart import display, playback

    obj = display.preview_object(lv, "lv.preview", resolution=2)
    playback.load_states(obj, [lv.parameters] * 3)
    playback.load_states(obj, [lv.parameters] * 2)
    assert [kb.name for kb in obj.data.shape_keys.key_blocks] == ["Basis", "state_0000", "state_0001"]


def test_wrong_state_shape_is_refused(addon, lv):
    from hermite_heart import display, playback

    obj = display.preview_object(lv, "lv.preview", resolution=2)
    with pytest.raises(ValueError, match="positions must have shape"):
        playback.load_positions(obj, np.zeros((2, 5, 3)))


def test_pv_image_pixels_and_png(addon, tmp_path):
    from hermite_heart import playback, pv_image

    v = np.array([50.0, 60.0, 70.0, 80.0])
    p = np.array([0.0, 0.5, 1.0, 2.0])
    rgba = pv_image.rasterise(v, p, width=200, height=150)
    red = (rgba[..., 0] > 0.7) & (rgba[..., 1] < 0.3)
    rows, cols = np.nonzero(red)
    # The curve rises to the right: its leftmost pixels are lower (larger row) than its rightmost.
    assert rows[cols.argmin()] > rows[cols.argmax()]
    img = playback.pv_image("pv", rgba)
    assert tuple(img.size) == (200, 150) and img.packed_file is not None
    path = pv_image.write_png(tmp_path / "pv.png", rgba)
    loaded = bpy.data.images.load(str(path))
    px = np.empty(200 * 150 * 4, dtype=np.float32)
    loaded.pixels.foreach_get(px)
    np.testing.assert_allclose(px.reshape(150, 200, 4)[::-1], rgba, atol=1 / 255)

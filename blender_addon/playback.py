"""Play a solution back: one shape key per state on the preview mesh, keyframed along the timeline.

Relative shape keys, each keyframed 0 → 1 → 0 around its own frame with linear interpolation,
so frame ``frame_start + i * frame_step`` shows state ``i`` exactly and frames between blend
two neighbouring states linearly (``../shared/docs/ecosystem.md`` §(c) "Shape-key playback").
Keyframes are inserted with ``keyframe_insert``; the interpolation is set through the action's
F-curves, found through the channelbag on Blender 4.4+ (slotted actions; 5.0 removed
``Action.fcurves``) and directly on 4.2/4.3.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import bpy
import numpy as np
from numpy.typing import NDArray

from .display import sampler_of

PREFIX = "state_"
# a beat's shape keys are named by their time, ``t_0.123s`` (:func:`time_names`)
TIME_KEY = re.compile(r"^t_\d+\.\d+s$")


def time_names(times: Sequence[float]) -> list[str]:
    """Shape-key names ``t_<seconds>s`` for states at ``times`` (s): milliseconds, or more
    decimals where states lie closer than that (names must be unique)."""
    for digits in range(3, 10):
        names = [f"t_{float(t):.{digits}f}s" for t in times]
        if len(set(names)) == len(names):
            return names
    raise ValueError("two states share a time; shape keys need distinct times")


def _fcurves(key: bpy.types.Key):
    action = key.animation_data.action
    slot = getattr(key.animation_data, "action_slot", None)
    if slot is None:  # Blender 4.2/4.3: legacy actions
        return action.fcurves
    from bpy_extras import anim_utils

    get = getattr(anim_utils, "action_get_channelbag_for_slot", None)
    bag = get(action, slot) if get else None
    if bag is None:
        bag = anim_utils.action_ensure_channelbag_for_slot(action, slot)
    return bag.fcurves


def clear_states(obj: bpy.types.Object) -> None:
    """Remove the state shape keys (and their animation) a previous load made."""
    key = obj.data.shape_keys
    if key is None:
        return
    for kb in [kb for kb in key.key_blocks if kb.name.startswith(PREFIX) or TIME_KEY.match(kb.name)]:
        obj.shape_key_remove(kb)
    if key.animation_data is not None:
        key.animation_data_clear()


def load_positions(
    obj: bpy.types.Object,
    positions: NDArray[np.float64],
    frame_start: int = 1,
    frame_step: int = 1,
    names: Sequence[str] | None = None,
) -> list[str]:
    """Add one keyframed shape key per state.

    Parameters
    ----------
    obj : preview (or any mesh) object with V vertices
    positions : ndarray, shape (S, V, 3)
        Vertex positions (mm) per state.
    frame_start, frame_step : int
        State ``i`` is shown at frame ``frame_start + i * frame_step``.
    names : sequence of str, optional
        The keys' names (default ``state_0000``, ...); a beat passes :func:`time_names`.

    Returns
    -------
    list of str
        Names of the shape keys, in state order.
    """
    pos = np.asarray(positions, dtype=np.float32)
    n_vert = len(obj.data.vertices)
    if pos.ndim != 3 or pos.shape[1:] != (n_vert, 3):
        raise ValueError(f"positions must have shape (states, {n_vert}, 3), got {pos.shape}")
    clear_states(obj)
    if obj.data.shape_keys is None:
        obj.shape_key_add(name="Basis", from_mix=False)
    wanted = [f"{PREFIX}{i:04d}" for i in range(pos.shape[0])] if names is None else list(names)
    if len(wanted) != pos.shape[0] or len(set(wanted)) != len(wanted):
        raise ValueError(f"need {pos.shape[0]} distinct shape-key names, got {len(set(wanted))}")
    names = []
    for i in range(pos.shape[0]):
        kb = obj.shape_key_add(name=wanted[i], from_mix=False)
        kb.data.foreach_set("co", pos[i].reshape(-1))
        names.append(kb.name)
    key = obj.data.shape_keys
    key.use_relative = True
    frames = [frame_start + i * frame_step for i in range(pos.shape[0])]
    for i, name in enumerate(names):
        kb = key.key_blocks[name]
        for j, value in ((i - 1, 0.0), (i, 1.0), (i + 1, 0.0)):
            if 0 <= j < len(frames):
                kb.value = value
                kb.keyframe_insert("value", frame=frames[j])
        kb.value = 0.0
    for fc in _fcurves(key):
        for kp in fc.keyframe_points:
            kp.interpolation = "LINEAR"
        fc.update()
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = frames[0], frames[-1]
    return names


def load_states(
    obj: bpy.types.Object, states: list[NDArray[np.float64]], frame_start: int = 1, frame_step: int = 1
) -> list[str]:
    """Shape keys from solver states: global parameter arrays (P, 3) of the preview's mesh."""
    sampler = sampler_of(obj)
    positions = sampler.positions_of_states(np.stack([np.asarray(s, dtype=np.float64) for s in states]))
    return load_positions(obj, positions, frame_start, frame_step)


def pv_image(name: str, rgba: NDArray[np.float32]) -> bpy.types.Image:
    """A packed Blender image of RGBA pixels (height, width, 4), row 0 at the top."""
    h, w = rgba.shape[:2]
    img = bpy.data.images.get(name)
    if img is not None:
        bpy.data.images.remove(img)
    img = bpy.data.images.new(name, width=w, height=h, alpha=True)
    img.pixels.foreach_set(
        np.ascontiguousarray(rgba[::-1], dtype=np.float32).reshape(-1)
    )  # Blender: bottom row first
    img.pack()
    img.use_fake_user = True  # nothing displays it by default; keep it through save/reload
    return img

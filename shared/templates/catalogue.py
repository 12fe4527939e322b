"""The built-in templates by name: heart-mesh builders, control-mesh builders and their defaults.

:data:`TEMPLATES` maps a name to a builder of the heart-mesh document; :data:`CONTROL_TEMPLATES`
maps the templates that are built as control meshes (and derived by
:func:`shared.subdivision.derive`) to their control-mesh builder, which takes the same options;
:func:`template_control_mesh` makes the control mesh of any of them. It sits here, above
:mod:`shared.subdivision`, because it needs both the templates and the control-mesh conversion.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

from ..documents.errors import DocumentError
from ..documents.mesh_document import MeshDocument
from ..subdivision.control_mesh import ControlMesh, control_mesh_from_heart_mesh
from .beam import beam
from .biventricular import biventricular, biventricular_control
from .four_chamber import four_chamber, four_chamber_control
from .lv_ellipsoid import lv_ellipsoid
from .sphere_shell import sphere_shell

TEMPLATES: dict[str, Callable[..., MeshDocument]] = {
    "lv-ellipsoid": lv_ellipsoid,
    "sphere-shell": sphere_shell,
    "beam": beam,
    "biventricular": biventricular,
    "four-chamber": four_chamber,
}
CONTROL_TEMPLATES: dict[str, Callable[..., ControlMesh]] = {
    "biventricular": biventricular_control,
    "four-chamber": four_chamber_control,
}


# Control meshes are for shaping, not solving: where a template's solver default is too coarse for
# the derived surface to follow the analytic one, the control mesh defaults finer. LV: with 6
# elements apex to base the grid-capped apex (normal turning ~38 deg across one cap row) leaves the
# derived surface up to 0.086 mm (2.9 % of the 3 mm wall) off the ellipsoids; with 12 it is 0.022 mm
# (0.74 %), inside the 1 % the issue asks for. Explicit options always win.
CONTROL_DEFAULTS: dict[str, dict[str, Any]] = {"lv-ellipsoid": {"longitudinal": 12}}


def template_control_mesh(name: str, **options: Any) -> ControlMesh:
    """The control mesh of a built-in template (``lv-ellipsoid``, ``sphere-shell``, ``beam``).

    Options are those of the template function (e.g. ``circumferential=12``), on top of
    :data:`CONTROL_DEFAULTS`. Poles become grid caps, so ``circumferential`` must be a multiple
    of 4 for the LV and the full sphere shell.
    """
    if name not in TEMPLATES:
        raise DocumentError("template", f"unknown template {name!r}; known: {sorted(TEMPLATES)}")
    if name in CONTROL_TEMPLATES:  # built as a control mesh in the first place (e.g. biventricular)
        return CONTROL_TEMPLATES[name](**options)
    opts = {**CONTROL_DEFAULTS.get(name, {}), **options}
    control = control_mesh_from_heart_mesh(TEMPLATES[name](**opts))
    meta = dict(control.metadata)
    meta["generator"] = f"hermite-heart template {name} --control"
    return replace(control, metadata=meta)

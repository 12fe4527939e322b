"""Built-in meshes: ``lv-ellipsoid``, ``sphere-shell``, ``beam``, ``biventricular``, ``four-chamber``.

:data:`TEMPLATES` maps a name to a builder of the heart-mesh document; :data:`CONTROL_TEMPLATES`
maps the templates that are built as control meshes (and derived by
:func:`shared.subdivision.derive`) to their control-mesh builder, which takes the same options.
"""

from __future__ import annotations

from .beam import beam
from .biventricular import biventricular, biventricular_control
from .four_chamber import four_chamber, four_chamber_control
from .lv_ellipsoid import lv_ellipsoid
from .sphere_shell import sphere_shell

TEMPLATES = {
    "lv-ellipsoid": lv_ellipsoid,
    "sphere-shell": sphere_shell,
    "beam": beam,
    "biventricular": biventricular,
    "four-chamber": four_chamber,
}
CONTROL_TEMPLATES = {"biventricular": biventricular_control, "four-chamber": four_chamber_control}

__all__ = [
    "CONTROL_TEMPLATES",
    "TEMPLATES",
    "beam",
    "biventricular",
    "biventricular_control",
    "lv_ellipsoid",
    "sphere_shell",
]

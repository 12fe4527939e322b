"""Built-in meshes: ``lv-ellipsoid``, ``sphere-shell``, ``beam``, ``biventricular``, ``four-chamber``.

:data:`TEMPLATES` maps a name to a builder of the heart-mesh document; :data:`CONTROL_TEMPLATES`
maps the templates that are built as control meshes (and derived by
:func:`shared.subdivision.derive`) to their control-mesh builder, which takes the same options;
:func:`template_control_mesh` makes the control mesh of any template (:mod:`.catalogue`).
"""

from __future__ import annotations

from .beam import beam
from .biventricular import biventricular, biventricular_control
from .catalogue import CONTROL_DEFAULTS, CONTROL_TEMPLATES, TEMPLATES, template_control_mesh
from .four_chamber import four_chamber, four_chamber_control
from .lv_ellipsoid import lv_ellipsoid
from .sphere_shell import sphere_shell

__all__ = [
    "CONTROL_DEFAULTS",
    "CONTROL_TEMPLATES",
    "TEMPLATES",
    "beam",
    "biventricular",
    "biventricular_control",
    "four_chamber",
    "four_chamber_control",
    "lv_ellipsoid",
    "sphere_shell",
    "template_control_mesh",
]

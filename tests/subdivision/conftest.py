"""The ``any_derivation`` fixture: one of every kind of derivation (see derivations.py)."""

from __future__ import annotations

import pytest
from derivations import cube, hemi, ico, lv, shell

from shared.subdivision import derive_hermite
from shared.templates import control_meshes as cm


@pytest.fixture(
    params=[
        "cube2",
        "cube4",
        "ico0",
        "ico1",
        "ellipsoid0",
        "hemi4",
        "shell_v2",
        "shell3_v1",
        "lv",
        "ball_v1",
        "ball_hybrid",
    ]
)
def any_derivation(request):
    """Every kind of derivation: surfaces, shells (V1, V2), the LV, a non-layered ball (V1, hybrid)."""
    return {
        "cube2": lambda: cube(2),
        "cube4": lambda: cube(4),
        "ico0": lambda: ico(0),
        "ico1": lambda: ico(1),
        "ellipsoid0": lambda: ico(0, (1.0, 0.75, 0.5)),
        "hemi4": lambda: hemi(4),
        "shell_v2": lambda: shell(2, 2, "auto"),
        "shell3_v1": lambda: shell(2, 3, "linear"),
        "lv": lambda: lv(),
        "ball_v1": lambda: derive_hermite(cm.cube_ball(2), scheme="linear"),
        "ball_hybrid": lambda: derive_hermite(cm.cube_ball(2, shell_layers=3)),
    }[request.param]()

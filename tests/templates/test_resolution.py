"""The template resolution table (shared/templates/resolution.py): element counts, quality, errors."""

from __future__ import annotations

import pytest

from shared.documents.errors import DocumentError
from shared.subdivision.derive import derive
from shared.templates import TEMPLATES, template_control_mesh
from shared.templates.resolution import (
    ELEMENT_COUNTS,
    GEOMETRIES,
    LEVELS,
    RESOLUTIONS,
    element_count,
    resolution_options,
)

CASES = [(t, r) for t in RESOLUTIONS for r in LEVELS]


@pytest.mark.parametrize(("template", "level"), CASES)
def test_each_resolution_derives_cleanly_with_its_documented_element_count(template, level):
    # the control mesh the add-on edits and derives, on the default (unloaded) geometry
    control = template_control_mesh(template, **resolution_options(template, level))
    doc, report = derive(control)
    assert control.n_elements == doc.n_elements == element_count(template, level)
    # the module docstring's measured minima: 0.231 (biventricular coarse) ... 0.859; 0.2 is the
    # templates' quality floor (tests/templates/test_*_template.py)
    assert report.ok and report.min_scaled_jacobian.min() >= 0.2


@pytest.mark.parametrize("template", sorted(RESOLUTIONS))
def test_levels_refine_and_the_count_does_not_depend_on_the_geometry(template):
    counts = [ELEMENT_COUNTS[template][lv] for lv in LEVELS]
    assert counts == sorted(counts) and len(set(counts)) == 3
    for geometry in GEOMETRIES[template]:
        control = template_control_mesh(template, **resolution_options(template, "coarse", geometry))
        assert control.n_elements == counts[0], geometry
    if template != "lv-ellipsoid":  # the heart-mesh builder derives the same control mesh
        assert TEMPLATES[template](**resolution_options(template, "coarse")).n_elements == counts[0]


def test_options_are_a_fresh_dict_and_unknown_names_are_refused_by_field():
    a = resolution_options("four-chamber", "coarse")
    a["k"] = 99
    assert resolution_options("four-chamber", "coarse")["k"] == 4
    assert resolution_options("biventricular", "default", "ed") == RESOLUTIONS["biventricular"]["default"]
    for args, path in (
        (("beam", "coarse"), "template"),
        (("four-chamber", "huge"), "resolution"),
        (("biventricular", "coarse", "tiny"), "geometry"),
    ):
        with pytest.raises(DocumentError) as e:
            resolution_options(*args)
        assert e.value.path == path


def test_the_reproduction_names_its_levels_on_this_table():
    from solver_service.reproduction.jafari2019 import LEVEL_OF, template_options

    for template, names in LEVEL_OF.items():
        for name, level in names.items():
            for geometry in GEOMETRIES[template]:
                got = template_options(template, name, geometry)
                assert got == resolution_options(template, level, geometry), (template, name)

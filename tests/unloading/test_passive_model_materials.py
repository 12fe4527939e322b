"""The unloading's passive model is the beat's: the same passive law on every element.

``unload.passive_model`` (the Klotz deflation, the fixed point and the unloading check all solve
on it) once gave every element ``HO_JAFARI``, while the beat makes the atria (element sets
``LA``/``RA``) twice as stiff, so an unloaded reference was the reference of a softer heart than
the one that beats (session 11: the human four-chamber check's passive inflation stalled at 61 %
of the load; with the beat's atria it converged). Both now take their laws from
``shared.documents.beat_request.beat_materials``. Here the laws of the passive model's request
(``passive_model`` builds exactly ``passive_request``'s) and of the beat's request are resolved
element by element by the FE setup's own rule (``mechanics.setup._regions``: a later
``materials`` entry governs the elements it covers, the rule ``build`` applies to both), on the
idealised four-chamber heart (230 elements; 0.45 CPU-s, 0.35 of it the mesh and its fibres;
assembling the model would add 2 CPU-s and test nothing more about the laws).
"""

from __future__ import annotations

import pytest

from shared.documents.beat_request import build_beat_request
from shared.documents.simulation_request import SimulationRequest
from shared.physiology.defaults import ATRIAL_STIFFENING, HO_JAFARI
from solver_service.mechanics.materials import MATERIALS
from solver_service.mechanics.setup import _regions
from solver_service.reproduction.jafari2019 import heart_mesh
from solver_service.unloading.unload import passive_request


@pytest.fixture(scope="module")
def heart():
    return heart_mesh("four-chamber", "coarse", "unloaded")


def _law_of_element(regions, n_elements):
    laws = [None] * n_elements
    for region in regions:
        for e in region.elements.tolist():
            assert laws[e] is None, f"element {e} in two regions"
            laws[e] = region.material
    assert None not in laws, "an element without a law"
    return laws


def test_the_passive_model_has_the_beats_law_on_every_element(heart):
    unloading = passive_request(heart)
    ours = _law_of_element(_regions(unloading.mesh, unloading), heart.n_elements)
    beat = SimulationRequest.from_dict(build_beat_request(heart))
    theirs = _law_of_element(_regions(beat.mesh, beat), heart.n_elements)
    differ = [e for e in range(heart.n_elements) if ours[e] != theirs[e]]
    assert not differ, f"{len(differ)} elements differ, e.g. {differ[:5]}"
    # and the laws are the declared physics (shared/physiology/defaults.py), not merely equal:
    # the ventricles HO_JAFARI, the atria a and af doubled; exact, the same floats multiplied
    ho = MATERIALS["holzapfel_ogden"]
    for name, law in (
        ("LV", HO_JAFARI),
        ("RV", HO_JAFARI),
        ("LA", HO_JAFARI.stiffened(ATRIAL_STIFFENING)),
        ("RA", HO_JAFARI.stiffened(ATRIAL_STIFFENING)),
    ):
        elements = heart.element_sets[name]
        assert len(elements) > 0, name
        assert all(ours[e] == ho(**law.parameters()) for e in elements.tolist()), name
    assert ATRIAL_STIFFENING != 1.0  # the atria's law differs from the ventricles'

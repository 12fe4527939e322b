"""The infarct's pieces that the coarse-heart tests do not reach (solver_service/reproduction/infarct.py):
the face-adjacency rule on collapsed faces, the default seed of a mesh without AHA sets, the most
apical of several groove candidates, and the region's document."""

from __future__ import annotations

import numpy as np
import pytest

from shared.physiology import fibres
from shared.templates.lv_ellipsoid import lv_ellipsoid
from solver_service.reproduction.infarct import (
    default_seed,
    element_centres,
    face_neighbours,
    groove_seed,
    grow_infarct,
)
from solver_service.reproduction.jafari2019 import heart_mesh


@pytest.fixture(scope="module")
def biv():
    return heart_mesh("biventricular", "coarse")


def test_face_neighbours_share_three_or_more_distinct_nodes():
    # e1 meets e0 on a collapsed face (corners 1, 3, 5, 5: three distinct nodes), e2 only on an edge
    elements = np.array(
        [
            [0, 1, 2, 3, 4, 5, 6, 7],
            [1, 8, 3, 9, 5, 10, 5, 11],
            [6, 7, 12, 13, 14, 15, 16, 17],
            [2, 3, 18, 19, 6, 7, 20, 21],  # a full face (2, 3, 6, 7) with e0
        ]
    )
    nbr = face_neighbours(elements)
    assert nbr[0] == {1, 3} and nbr[1] == {0} and nbr[2] == set() and nbr[3] == {0}


def test_the_default_seed_without_aha_sets_is_apical_and_anterior():
    lv = fibres.with_template_fibres(lv_ellipsoid(8, 4, 1))
    assert "apical_anterior" not in lv.element_sets
    seed = default_seed(lv)
    c = element_centres(lv)[lv.element_sets["LV"]]
    s = element_centres(lv)[seed]
    # the §2.6 rule on the normalised centres: the most anterior (+y) and apical (−z) element
    span = c.max(axis=0) - c.min(axis=0)
    score = (c[:, 1] - c[:, 1].min()) / span[1] - (c[:, 2] - c[:, 2].min()) / span[2]
    assert seed == int(lv.element_sets["LV"][np.argmax(score)])
    assert s[1] > 0.5 * c[:, 1].max() and s[2] <= np.quantile(c[:, 2], 0.3)
    region = grow_infarct(lv, 0.1)
    assert region.seed == seed and seed in region.elements


def test_the_groove_seed_is_the_most_apical_candidate(biv):
    # the templates have one apical_anterior element on the septum per mesh; widen the set by the
    # lowest-numbered LV element beside the septum that lies higher, so that there is a choice
    nbr = face_neighbours(biv.elements)
    septum = set(biv.element_sets["septum"].tolist())
    lv = set(biv.element_sets["LV"].tolist())
    z = element_centres(biv)[:, 2]
    (only,) = [int(e) for e in biv.element_sets["apical_anterior"] if nbr[int(e)] & septum and int(e) in lv]
    extra = min(e for e in lv - septum if nbr[e] & septum and z[e] > z[only])
    widened = np.array([extra, *biv.element_sets["apical_anterior"].tolist()])  # listed first
    sets = {**biv.element_sets, "apical_anterior": widened}
    wider = type(biv).from_dict({**biv.to_dict(), "element_sets": sets})
    assert wider.element_sets["apical_anterior"][0] == extra  # so the choice is made by height, not order
    assert groove_seed(wider) == only == groove_seed(biv)


def test_the_region_document_carries_what_it_measured(biv):
    region = grow_infarct(biv, 0.15)
    d = region.to_dict()
    assert d == {
        "elements": region.elements.tolist(),
        "fraction": region.fraction,
        "volume_mm3": region.volume_mm3,
        "wall_volume_mm3": region.wall_volume_mm3,
        "seed": region.seed,
        "wall_set": "LV",
    }
    assert d["volume_mm3"] == pytest.approx(d["fraction"] * d["wall_volume_mm3"], rel=1e-12)

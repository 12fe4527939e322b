"""The fixed-point unloading (physiology.md §4.3) on the coarsest LV: fast, in the default suite.

X^{k+1} = X^k + (x_target − x(X^k)): the residual's sign is what makes the iteration contract
(the wall is stiff enough that x(X) − X, the inflation displacement, changes slowly with X). With
the sign flipped the update adds the displacement instead of removing it and the error grows. So
the check is the method's own convergence, read two ways: the error history falls by at least a
factor 3 per iteration (measured 0.080 → 0.018 → 0.0025 here, factors 4.3 and 7.4), and the
returned reference, inflated again by a freshly built model, lands on the target to the last
reported error (an independent re-evaluation, not the iteration's own number).
"""

from __future__ import annotations

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from shared.documents.mesh_document import MeshDocument
from shared.physiology import fibres
from shared.templates.lv_ellipsoid import lv_ellipsoid
from solver_service.unloading.unload import cavity_volumes_ml, fixed_point_unload, inflate, passive_model

EDP = {"lv": 8.0}  # mmHg


@pytest.fixture(scope="module")
def lv():
    return fibres.with_template_fibres(lv_ellipsoid(4, 2, 1, size="human"))


@pytest.mark.parametrize("aitken", [False, True])
def test_fixed_point_contracts_and_its_reference_reinflates_onto_the_target(lv, aitken):
    with threadpool_limits(limits=1):
        ref, note = fixed_point_unload(lv, EDP, tol=1e-12, max_iterations=2, steps=2, aitken=aitken)
        errors = note["errors"]
        assert len(errors) == 3 and not note["converged"] and note["iterations"] == 2
        assert note["method"] == "fixed-point" and note["aitken"] is aitken and note["wall_s"] > 0.0
        assert ref.metadata["unloading"]["method"] == "fixed-point"  # the report travels with the mesh
        assert errors[0] > 0.02  # the loaded LV is far from its reference: the test has teeth
        assert errors[1] < errors[0] / 3 and errors[2] < errors[1] / 3, errors
        # the reference is smaller than the loaded target (unloading deflates)
        assert note["volumes_ml"]["lv"] < note["target_ml"]["lv"]
        back = MeshDocument.from_dict(ref.to_dict())
        model = passive_model(back, tuple(EDP))
        x, _ = inflate(model, EDP, steps=2)
    loaded = model.deformed_parameters(x)
    err = float(np.linalg.norm(loaded - lv.parameters)) / float(np.linalg.norm(lv.parameters))
    # the same reference and load solved again: equal to the last error up to the Newton tolerance
    assert err == pytest.approx(errors[-1], rel=1e-3)
    assert cavity_volumes_ml(lv, loaded)["lv"] == pytest.approx(cavity_volumes_ml(lv)["lv"], rel=2e-2)

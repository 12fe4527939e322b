"""The transverse directions of the active stress (``beat.active.transverse_directions``).

``sheet_and_normal``: ``S = sigma ((1 - eta) f f + eta I)``; ``sheet``: ``S = sigma (f f + eta s s)``,
the in-plane cross-fibre direction only (solver_service/mechanics/active_stress.py). Checked:
the tensor in the fibre frame, the tangent against central differences of S in E, and the
request option (validated, kept only when chosen so older requests keep their digest).
"""

from __future__ import annotations

import numpy as np
import pytest

from shared.documents.beat_request import BeatChoices, build_beat_request
from shared.documents.errors import DocumentError
from shared.documents.simulation_request import SimulationRequest
from shared.templates.lv_ellipsoid import lv_ellipsoid
from solver_service.fem.voigt import stress_to_voigt
from solver_service.mechanics.active_stress import active_terms, transverse_tensor


def _frames(rng, k):
    Q, _ = np.linalg.qr(rng.normal(size=(k, 3, 3)))
    return Q * np.sign(np.linalg.det(Q))[:, None, None]  # right-handed: columns f, s, n


@pytest.mark.parametrize("transverse", ["sheet_and_normal", "sheet"])
def test_the_tensor_in_the_fibre_frame(transverse):
    R = _frames(np.random.default_rng(0), 5)
    A = transverse_tensor(R, 0.3, transverse)
    local = np.einsum("kia,kij,kjb->kab", R, A, R)  # components in (f, s, n)
    want = np.diag([1.0, 0.3, 0.0 if transverse == "sheet" else 0.3])
    assert np.abs(local - want).max() < 1e-15


def test_an_unknown_direction_is_refused():
    with pytest.raises(ValueError, match="transverse must be one of"):
        transverse_tensor(np.eye(3)[None], 0.3, "normal")


@pytest.mark.parametrize("transverse", ["sheet_and_normal", "sheet"])
def test_the_active_tangent_is_the_derivative_of_the_stress(transverse):
    """D = dS/dE (Voigt, engineering shear) against central differences, for a tension
    sigma(I4) = 40 (I4 - 0.8)^2 + 5 kPa (smooth, with a non-zero derivative)."""
    rng = np.random.default_rng(1)
    k = 4
    R = _frames(rng, k)
    F = np.eye(3) + 0.2 * rng.normal(size=(k, 3, 3))
    C = np.einsum("kji,kjl->kil", F, F)
    eta = np.array([0.0, 0.3, 0.5, 1.0])

    def stress(C):
        f = R[..., 0]
        I4 = np.einsum("ki,kij,kj->k", f, C, f)
        return active_terms(R, 40 * (I4 - 0.8) ** 2 + 5, 80 * (I4 - 0.8), eta, True, transverse)

    _, D = stress(C)
    h = 1e-6
    pairs = [(0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1)]  # the Voigt order of stress_to_voigt
    for w, (i, j) in enumerate(pairs):
        dE = np.zeros((3, 3))
        dE[i, j] = dE[j, i] = 1.0 if i == j else 0.5  # engineering shear: gamma = 2 E_ij
        Sp, _ = stress(C + 2 * h * dE)  # C = I + 2E
        Sm, _ = stress(C - 2 * h * dE)
        fd = stress_to_voigt((Sp - Sm) / (2 * h))
        # central differences of a quadratic in E: exact up to round-off of S ~ 1e2 kPa / h
        assert np.abs(fd - D[..., :, w]).max() < 1e-6 * np.abs(D).max(), (transverse, w)


def test_the_request_option_is_validated_and_written_only_when_chosen():
    mesh = lv_ellipsoid(4, 2, 1)
    plain = build_beat_request(mesh)
    assert "transverse_directions" not in plain["beat"]["active"]  # the old requests' digest
    sheet = build_beat_request(mesh, BeatChoices(transverse_directions="sheet"))
    assert sheet["beat"]["active"]["transverse_directions"] == "sheet"
    assert SimulationRequest.from_dict(sheet).digest() != SimulationRequest.from_dict(plain).digest()
    active = {**sheet["beat"]["active"], "transverse_directions": "n"}
    bad = {**sheet, "beat": {**sheet["beat"], "active": active}}
    with pytest.raises(DocumentError) as e:
        SimulationRequest.from_dict(bad)
    assert e.value.path == "beat.active.transverse_directions"

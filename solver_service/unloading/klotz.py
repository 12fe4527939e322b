"""Klotz et al. 2006/2007 end-diastolic pressure–volume relation, ``../shared/docs/physiology.md`` §4.1.

From one measured point (EDV in mL, EDP in mmHg):

- unloaded volume V0 = EDV·(0.6 − 0.006·EDP);
- V30 = V0 + (EDV − V0)/(EDP/An)^(1/Bn), An = 27.78 mmHg, Bn = 2.76;
- normalised EDPVR P(V) = An·[(V − V0)/(V30 − V0)]^Bn, through (EDV, EDP) and (V30, An = 27.78 mmHg)
  (§4.1 says "(V30, 30 mmHg)": only approximately, An is a fit constant);
- single-beat power law P = α·V^β (Klotz 2007): for EDP ≤ 22 mmHg β = ln(EDP/30)/ln(EDV/V30),
  α = 30/V30^β; otherwise with V15 = 0.8·(V30 − V0) + V0, β = ln(EDP/15)/ln(EDV/V15), α = EDP/EDV^β.

Issue 12 deflates the imaged geometry to V0 (§4.2) and uses P(V) as the passive target.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shared.documents.errors import DocumentError

AN = 27.78  # mmHg
BN = 2.76


@dataclass(frozen=True)
class KlotzEDPVR:
    """The Klotz EDPVR of one chamber; volumes mL, pressures mmHg (build with :func:`klotz_edpvr`)."""

    edv: float
    edp: float
    v0: float
    v30: float
    alpha: float  # mmHg/mL^β
    beta: float

    def pressure(self, volume: ArrayLike) -> NDArray[np.float64]:
        """Normalised EDPVR An·[(V − V0)/(V30 − V0)]^Bn (mmHg) for V (mL); 0 below V0."""
        x = np.maximum(np.asarray(volume, dtype=float) - self.v0, 0.0) / (self.v30 - self.v0)
        return AN * x**BN

    def volume(self, pressure: ArrayLike) -> NDArray[np.float64]:
        """Inverse of :meth:`pressure`: V (mL) at p ≥ 0 (mmHg)."""
        p = np.asarray(pressure, dtype=float)
        if np.any(p < 0):
            raise ValueError("pressure must be non-negative for the inverse EDPVR")
        return self.v0 + (self.v30 - self.v0) * (p / AN) ** (1.0 / BN)

    def power_law_pressure(self, volume: ArrayLike) -> NDArray[np.float64]:
        """Klotz 2007 single-beat form α·V^β (mmHg) for V (mL)."""
        return self.alpha * np.asarray(volume, dtype=float) ** self.beta


def klotz_edpvr(edv: float, edp: float, path: str = "") -> KlotzEDPVR:
    """The Klotz EDPVR through (EDV mL, EDP mmHg); bad values raise DocumentError at ``path.edv``/``edp``."""
    prefix = f"{path}." if path else ""
    for name, value in (("edv", edv), ("edp", edp)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise DocumentError(f"{prefix}{name}", f"expected a finite number, got {value!r}")
    if edv <= 0:
        raise DocumentError(f"{prefix}edv", f"must be positive, got {edv!r}")
    if not 0 < edp < 100:
        # V0 = EDV·(0.6 − 0.006·EDP) must stay positive (EDP < 100) and EDP/An must be > 0.
        raise DocumentError(f"{prefix}edp", f"must lie in (0, 100) mmHg, got {edp!r}")
    v0 = edv * (0.6 - 0.006 * edp)
    v30 = v0 + (edv - v0) / (edp / AN) ** (1.0 / BN)
    if edp <= 22.0:
        beta = math.log(edp / 30.0) / math.log(edv / v30)
        alpha = 30.0 / v30**beta
    else:
        v15 = 0.8 * (v30 - v0) + v0
        beta = math.log(edp / 15.0) / math.log(edv / v15)
        alpha = edp / edv**beta
    return KlotzEDPVR(float(edv), float(edp), v0, v30, alpha, beta)

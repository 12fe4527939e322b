"""The FE heart's 0D surrogate whose chamber laws hold across loads (issue 25).

R1 with the FE case's circulation, each FE ventricle replaced by a
:class:`~solver_service.circulation.chamber_law.ChamberLaw` fitted to its FE beat (exponential
EDPVR, ESPVR with its own volume intercept). Unlike :func:`~.calibrate.fe_surrogate` (R1's
linear law through v0, fitted by the beat protocol's rule), the fit on one circulation predicts
the same FE heart under another: fitted on the draft heart's uncalibrated run, its LV work
misses the two other stored FE runs by +8.2 and +9.5 % (its own by +8.1 %), where the elastance
surrogate misses by +50.7 and +186 % (docs/reproduction-metrics.md §2).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..circulation.chamber_law import ChamberLaw, fit_chamber_law, laws_from_dict
from ..circulation.parameters import R1Parameters

MMHG_TO_KPA = 0.133322


@dataclass(frozen=True)
class FEHeart:
    """A 0D heart: ``params`` (R1, the circulation) and the fitted ``laws`` of its FE chambers."""

    params: R1Parameters
    laws: dict[str, ChamberLaw]

    def with_params(self, params: R1Parameters) -> FEHeart:
        """The same chambers under another circulation."""
        return replace(self, params=params)

    def to_dict(self) -> dict[str, Any]:
        return {"laws": {c: law.to_dict() for c, law in self.laws.items()}}

    @classmethod
    def from_dict(cls, d: dict[str, Any], params: R1Parameters) -> FEHeart:
        return cls(params=params, laws=laws_from_dict(d.get("laws")))


def fe_heart_of_beat(
    t: NDArray[np.float64], chambers: dict[str, tuple[NDArray, NDArray]], circulation: dict[str, Any] | None
) -> FEHeart:
    """:class:`FEHeart` of one FE beat: ``t`` (n,) s from the beat's start, ``chambers`` FE
    chamber → (volume (n,) mL, pressure (n,) kPa), ``circulation`` the case's R1 overrides."""
    params = R1Parameters.from_dict(circulation or {}, path="circulation")
    laws = {}
    for ch, (v, p) in chambers.items():
        try:
            laws[ch] = fit_chamber_law(t, v, np.asarray(p, dtype=float) / MMHG_TO_KPA, getattr(params, ch),
                                       params.cycle_length)  # fmt: skip
        except ValueError as exc:
            raise ValueError(f"FE chamber {ch!r}: {exc}") from exc
    return FEHeart(params=params, laws=laws)


def fe_heart(solution, circulation: dict[str, Any] | None, beat: int = -1) -> FEHeart:
    """:class:`FEHeart` of FE beat ``beat`` of a beat solution (its LV and RV; FE atria of the
    four-chamber mesh keep R1's laws, as in the beat protocol's reseed)."""
    b = solution.beat["beats"][beat]
    t = np.asarray(solution.series["t"])
    sel = (t >= b["t_start"] - 1e-9) & (t <= b["t_end"] + 1e-9)
    ch = {
        c: (np.asarray(solution.series[f"{c}.v_ml"])[sel], np.asarray(solution.series[f"{c}.p_kpa"])[sel])
        for c in ("lv", "rv")
        if c in solution.beat["chambers"]
    }
    return fe_heart_of_beat(t[sel] - b["t_start"], ch, circulation)


__all__ = ["FEHeart", "fe_heart", "fe_heart_of_beat"]

"""Closed-loop 0D circulation (``../shared/docs/physiology.md`` §3), pure numpy, no FE imports.

- :mod:`.parameters`: R1 parameters (frozen dataclasses) and their ``from_dict`` overrides.
- :mod:`.activation`: the cosine activation φ(t) and chamber elastances.
- :mod:`.network`: the loop's orders, incidence matrix and constant per-parameter arrays.
- :mod:`.r1`: state, pressures, flows, the implicit (backward-Euler) step that the FE coupling
  calls (scheme C, §3.4), and 0D-only runs with elastance chambers.
- :mod:`.r1_rk4`: the explicit RK4 reference run of those 0D-only runs (Python floats).
- :mod:`.surrogate`: the elastance law pushed through the FE coupling interface (test driver).
- :mod:`.metrics`: per-beat EDV, ESV, SV, EF, peak p, EDP and work W = −∮ p dV (§5.1).
- :mod:`.regazzoni`: our implementation of Regazzoni 2020 (§3.2), the cross-check.

This package imports only numpy, scipy, the standard library and :mod:`shared.documents.errors`
(``tests/contract/test_import_boundaries.py``).
"""

from .parameters import R1Parameters
from .r1 import R1State, StepResult, implicit_step, initial_state, run

__all__ = ["R1Parameters", "R1State", "StepResult", "implicit_step", "initial_state", "run"]

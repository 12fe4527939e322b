"""Reproduction of Jafari, Pszczolkowski & Krishnamurthy 2019 (``../shared/docs/physiology.md`` §0).

:mod:`.protocol` builds the paper's heartbeat requests (materials, activation, constraints),
:mod:`.infarct` grows the infarct element set, :mod:`.metrics` evaluates the §5.2 geometric
metrics at material points, :mod:`.report` writes Table 3, the PV loops and the provenance, and
:mod:`.jafari2019` runs healthy and infarct side by side (``hermite-heart reproduce jafari2019``).
"""

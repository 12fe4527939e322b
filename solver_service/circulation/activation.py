"""Cosine activation pulse φ(t) and chamber elastance E(t), ``../shared/docs/physiology.md`` §3.1.

With s = mod(t − tC, T_cycle): φ = ½(1 − cos(πs/TC)) for s < TC, ½(1 + cos(π(s − TC)/TR)) for
TC ≤ s < TC + TR, 0 otherwise (the Regazzoni 2022 / Blanco 2010 shape). All functions accept
scalars or arrays of times (s) and return arrays of the same shape.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .parameters import Elastance


def activation(
    t: ArrayLike, onset: ArrayLike, contraction: ArrayLike, relaxation: ArrayLike, cycle: float
) -> NDArray[np.float64]:
    """φ(t) ∈ [0, 1] (dimensionless) for times ``t`` (s); onset, durations and cycle in s.

    Arguments broadcast: times (n, 1) against per-chamber onsets and durations (4,) give (n, 4).
    """
    onset = np.asarray(onset, dtype=float)
    contraction = np.asarray(contraction, dtype=float)
    relaxation = np.asarray(relaxation, dtype=float)
    s = np.mod(np.asarray(t, dtype=float) - onset, cycle)
    rise = 0.5 * (1.0 - np.cos(np.pi * s / contraction))
    fall = 0.5 * (1.0 + np.cos(np.pi * (s - contraction) / relaxation))
    return np.where(s < contraction, rise, np.where(s < contraction + relaxation, fall, 0.0))


def elastance(chamber: Elastance, t: ArrayLike, cycle: float) -> NDArray[np.float64]:
    """E(t) = emin + eact·φ(t) in mmHg/mL for a chamber block at times ``t`` (s)."""
    phi = activation(t, chamber.onset, chamber.contraction, chamber.relaxation, cycle)
    return chamber.emin + chamber.eact * phi

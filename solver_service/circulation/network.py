"""The R1 loop as arrays: compartment, flow and valve orders, the incidence matrix and the
constant per-parameter arrays (conductances, unstressed volumes, elastance pulses).

Compartment j drains through flow j into compartment j + 1 (mod 8); see :mod:`.r1`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .parameters import R1Parameters

COMPARTMENTS = ("la", "lv", "sa", "sv", "ra", "rv", "pa", "pv")
FLOWS = ("mv", "av", "sys", "sven", "tv", "pvv", "pul", "pven")
VALVES = ("mv", "av", "tv", "pvv")
CHAMBERS = ("la", "lv", "ra", "rv")
CHAMBER_IDX = np.array([0, 1, 4, 5])
VESSEL_IDX = np.array([2, 3, 6, 7])
VALVE_IDX = np.array([0, 1, 4, 5])
UP = np.arange(8)
DOWN = (np.arange(8) + 1) % 8
# N[k, j] = +1 if flow j enters compartment k, −1 if it leaves it.
INCIDENCE = np.zeros((8, 8))
INCIDENCE[DOWN, np.arange(8)] = 1.0
INCIDENCE[UP, np.arange(8)] = -1.0


class Network(NamedTuple):
    g: NDArray[np.float64]  # (8,) conductances 1/R (mL/(s·mmHg))
    v0: NDArray[np.float64]  # (8,) unstressed volumes (mL)
    a_vessel: NDArray[np.float64]  # (4,) 1/C of sa, sv, pa, pv (mmHg/mL)
    emin: NDArray[np.float64]  # (4,) la, lv, ra, rv
    eact: NDArray[np.float64]
    onset: NDArray[np.float64]
    contraction: NDArray[np.float64]
    relaxation: NDArray[np.float64]


# The key under which a parameter object keeps its own arrays (see `network`).
_CACHE_KEY = "_network_arrays"


def network(params: R1Parameters) -> Network:
    """The loop's constant arrays, built once per parameter object and kept on it.

    The RHS calls this at every stage of every step, so the arrays are built once. They live in
    the frozen object's ``__dict__`` beside its fields: ``dataclasses.fields``, ``asdict``, ``==``
    and ``replace`` ignore them (a replaced object builds its own), and no module-level table keyed
    by ``id()`` can hand a new object a dead one's arrays. Every field is a frozen dataclass, so
    the arrays cannot go stale.
    """
    hit = params.__dict__.get(_CACHE_KEY)
    if hit is not None:
        return hit
    net = _build(params)
    object.__setattr__(params, _CACHE_KEY, net)
    return net


def _build(params: R1Parameters) -> Network:
    r = params.resistances
    chambers = [getattr(params, c) for c in CHAMBERS]
    vessels = [params.sa, params.sv, params.pa, params.pv]
    v0 = np.empty(8)
    v0[CHAMBER_IDX] = [c.v0 for c in chambers]
    v0[VESSEL_IDX] = [v.v0 for v in vessels]
    net = Network(
        g=1.0 / np.array([r.mv, r.av, r.sys, r.sven, r.tv, r.pvv, r.pul, r.pven]),
        v0=v0,
        a_vessel=1.0 / np.array([v.compliance for v in vessels]),
        emin=np.array([c.emin for c in chambers]),
        eact=np.array([c.eact for c in chambers]),
        onset=np.array([c.onset for c in chambers]),
        contraction=np.array([c.contraction for c in chambers]),
        relaxation=np.array([c.relaxation for c in chambers]),
    )
    return net

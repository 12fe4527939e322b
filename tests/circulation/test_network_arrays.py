"""The loop's constant arrays are kept on their parameter object, never handed to another one."""

from __future__ import annotations

import dataclasses
import gc
import pickle

import numpy as np

from solver_service.circulation.network import network
from solver_service.circulation.parameters import R1Parameters, Resistances


def test_arrays_are_built_once_per_object_and_follow_its_fields():
    p = R1Parameters()
    net = network(p)
    assert network(p) is net
    # A replaced object (another resistance) must get its own arrays, not the first one's.
    q = dataclasses.replace(p, resistances=Resistances(mv=2 * p.resistances.mv))
    assert network(q).g[0] == 0.5 * net.g[0]
    # The cache is no field: equality, asdict and pickling see the same parameters.
    assert q != p and dataclasses.asdict(p) == dataclasses.asdict(R1Parameters())
    assert p == R1Parameters() and pickle.loads(pickle.dumps(p)) == p


def test_a_new_object_at_a_dead_ones_address_gets_its_own_arrays():
    # An id()-keyed table could return a collected object's arrays to a new object that happens
    # to reuse its address; build and drop many objects with different resistances and check each.
    for k in range(200):
        p = R1Parameters(resistances=Resistances(mv=0.001 * (k + 1)))
        assert np.isclose(network(p).g[0], 1.0 / (0.001 * (k + 1)))
        del p
        gc.collect()

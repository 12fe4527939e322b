"""Solver outputs of the code on PYTHONPATH, dumped or compared bitwise (issues 21 and 27).

The four-chamber coupled body evaluation at a random small state (residual and tangent, and the
residual alone) and Land P2 solved by each Newton strategy (iterations, residual histories,
fields, volumes). The proof that the kernels/newton splits and the threaded element loop changed
nothing: dump from the old tree, compare from the new one at ``HERMITE_HEART_THREADS`` 1 and 2.

usage::

    PYTHONPATH=<old> HERMITE_HEART_THREADS=1 python benchmarks/solver_identity.py dump FILE
    PYTHONPATH=<new> HERMITE_HEART_THREADS=2 python benchmarks/solver_identity.py compare FILE

Exit status 1 when anything differs.
"""

import pickle
import sys
import tempfile
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from shared.documents.simulation_request import SimulationRequest
from solver_service import land
from solver_service.protocols.beat import build_beat
from solver_service.reproduction.jafari2019 import Options, prepare
from solver_service.reproduction.protocol import jafari_request
from solver_service.simulate import run_simulation

out = {}
with threadpool_limits(limits=1):
    mesh, _, _ = prepare(Options(out=Path(tempfile.gettempdir()), mesh="four-chamber", quick=True))
    model = build_beat(SimulationRequest.from_dict(jafari_request(mesh, beats=1)))
    body = model.body
    x = 1e-3 * np.random.default_rng(0).standard_normal(body.problem.dofmap.n_dofs)
    ev = body.evaluate(x, np.ones(len(body.loads)), True)
    out["4ch"] = [np.asarray(ev.residual), ev.tangent.data, ev.tangent.indices, ev.tangent.indptr]
    ev2 = body.evaluate(x, np.ones(len(body.loads)), False)
    out["4ch_res"] = np.asarray(ev2.residual)
    for strat in ("newton", "newton-krylov", "modified-newton", "secant"):
        d = land.problem2().to_dict()
        d["solver"]["strategy"] = strat
        doc = run_simulation(SimulationRequest.from_dict(d))
        keep = (
            "outcome",
            "load_fraction",
            "pressure_field",
            "newton_iterations",
            "residuals",
            "cavity_volumes",
            "probes",
        )
        arrays = [getattr(doc, k) for k in keep]
        disp = [getattr(doc, k) for k in vars(doc) if k.startswith("displacement") or k == "states"]
        out["p2_" + strat] = pickle.dumps((arrays, disp, sorted(vars(doc))))
mode, path = sys.argv[1], Path(sys.argv[2])
if mode == "dump":
    path.write_bytes(pickle.dumps(out))
else:
    ref = pickle.loads(path.read_bytes())
    bad = 0
    for k, v in ref.items():
        w = out[k]
        same = pickle.dumps(v) == pickle.dumps(w)
        print(k, "identical" if same else "DIFFERS")
        bad += not same
    sys.exit(1 if bad else 0)

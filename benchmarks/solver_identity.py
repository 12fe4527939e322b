"""Solver outputs of the code on PYTHONPATH, dumped or compared bitwise (issues 21 and 27).

The four-chamber coupled body evaluation at a random small state (residual and tangent, and the
residual alone), Land P2 solved by each Newton strategy (iterations, residual histories,
fields, volumes), and one beat of the surrogate LV (``ElastanceBody``, as
tests/solver/test_beat_coupling.py) through the coupled step :func:`solve_step` by each coupled
strategy and by modified Newton with Anderson acceleration (every step's iterations, residual
and volume histories, states, factorisations, refactorisation reasons). The proof that the
kernels/newton splits, the threaded element loop and the coupled step's strategy objects
changed nothing: dump from the old tree, compare from the new one at ``HERMITE_HEART_THREADS``
1 and 2.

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
from solver_service.circulation.activation import elastance
from solver_service.circulation.metrics import MMHG_TO_KPA
from solver_service.circulation.parameters import R1Parameters
from solver_service.circulation.r1 import COMPARTMENTS, run
from solver_service.mechanics import coupling
from solver_service.mechanics.coupled_body import ElastanceBody
from solver_service.mechanics.linear_solver import LinearSolver
from solver_service.protocols.beat import build_beat
from solver_service.protocols.zero_d import ML_TO_MM3, CirculationStep
from solver_service.reproduction.jafari2019 import Options, prepare
from solver_service.reproduction.protocol import jafari_request
from solver_service.simulate import run_simulation

# the options of the coupled step: one class since issue 27's last item, CouplingOptions before
options = getattr(coupling, "coupled_options", None) or coupling.CouplingOptions


def surrogate_beat(**opts) -> list:
    """Every coupled step's outcome over one beat of the surrogate LV (dt 1 ms)."""
    solver, steps, p = LinearSolver("dense"), [], R1Parameters.from_dict({})

    def step(state, t_next, dt_, p):
        e = float(elastance(p.lv, t_next, p.cycle_length))
        body = ElastanceBody(np.array([e * MMHG_TO_KPA / ML_TO_MM3]), np.array([p.lv.v0 * ML_TO_MM3]))
        i = COMPARTMENTS.index("lv")
        zd = CirculationStep(state, t_next, dt_, p, ("lv",))
        res = coupling.solve_step(
            body, zd, state.volumes[[i]] * ML_TO_MM3, state.pressures[[i]] * MMHG_TO_KPA, solver,
            options(vtol=1e-10, **opts), scale=1.0,
        )  # fmt: skip
        r = vars(res).copy()
        r.pop("timings")
        steps.append(r)
        zd(res.P)
        return zd.last.state

    run(p, beats=1, dt=1e-3, step=step)
    return steps


out = {}
with threadpool_limits(limits=1):
    mesh, _, _ = prepare(
        Options(out=Path(tempfile.gettempdir()), mesh="four-chamber", anatomy="idealised", quick=True)
    )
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
    for strat in ("newton", "newton-krylov", "modified-newton", "secant"):
        out["coupled_" + strat] = pickle.dumps(surrogate_beat(strategy=strat))
    out["coupled_anderson"] = pickle.dumps(surrogate_beat(strategy="modified-newton", anderson=5))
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

"""THE solver entry point: a :class:`SimulationRequest` in, a :class:`SolutionDocument` out.

The fixed parts of a simulation are built by :func:`solver_service.mechanics.setup.build`
(shared by every protocol; re-exported here with :class:`Setup` for the callers that import
them from this module). This module dispatches by ``request.protocol``: ``static``
(:mod:`solver_service.protocols.static`, load stepping) or ``beat``
(:mod:`solver_service.protocols.beat`, the heartbeat coupled to the circulation).

``run_simulation`` never raises for a diverging solve (it returns ``outcome="failed"`` with a
structured ``failure``); it raises :class:`~shared.documents.errors.DocumentError` only for a request
that :func:`validate_request` rejects. Progress dicts: ``{"step", "load_fraction",
"newton_iteration", "residual", "elapsed_s"}``; ``should_stop`` is polled between load steps.
"""

from __future__ import annotations

import os
from collections.abc import Callable

from shared.documents.simulation_request import SimulationRequest
from shared.documents.solution_document import SolutionDocument

from .mechanics.setup import Setup, build

Progress = Callable[[dict], None]

__all__ = ["Progress", "Setup", "build", "run_simulation", "validate_request"]


def validate_request(request: SimulationRequest) -> None:
    """Raise DocumentError(path, message) for anything that would stop a solve before it starts."""
    if request.protocol == "beat":
        from .protocols.beat import build_beat

        build_beat(request)
        return
    build(request, assemble=False)


def run_simulation(
    request: SimulationRequest,
    *,
    progress: Progress | None = None,
    should_stop: Callable[[], bool] | None = None,
    resume_from: SolutionDocument | None = None,
) -> SolutionDocument:
    """Solve a request; see the module docstring.

    BLAS runs with ``HERMITE_HEART_BLAS_THREADS`` threads (default 1) during the solve: the
    kernels are many small batched products, where OpenBLAS threads cost more than they give,
    and the service runs one solve per worker process anyway. Measured on the 2-core machine,
    Land P2 (6x4x1): 8.7 s with OpenBLAS's default threads, 5.0 s with one.
    """
    from threadpoolctl import threadpool_limits

    from .mechanics.linear_solver import preload_mumps

    # the limit covers only the libraries loaded when it is set: MUMPS brings its own OpenBLAS,
    # which the first factorisation would load unlimited (2 threads per case on 2 cores: a
    # four-chamber 5-rhs back-solve 89 vs 25 ms CPU, 228 vs 48 ms wall at load 12)
    preload_mumps()
    threads = int(os.environ.get("HERMITE_HEART_BLAS_THREADS", "1"))
    with threadpool_limits(limits=threads):
        if request.protocol == "beat":
            from .protocols.beat import run_beat

            return run_beat(request, progress=progress, should_stop=should_stop, resume_from=resume_from)
        from .protocols.static import run_static

        return run_static(request, progress=progress, should_stop=should_stop, resume_from=resume_from)

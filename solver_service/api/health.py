"""``/healthz`` and ``/v1/version``."""

from __future__ import annotations

import platform

from fastapi import APIRouter, HTTPException

from .. import __version__
from .dependencies import CensusDep, RunnerDep
from .schemas import ErrorBody, Health, Version

router = APIRouter(tags=["service"])


@router.api_route(
    "/healthz", methods=["GET", "HEAD"], response_model=Health, responses={503: {"model": ErrorBody}}
)
async def healthz(census: CensusDep, runner: RunnerDep) -> Health:
    """Liveness: the database answered within the last seconds; counts of queued and running jobs.

    Answered on the event loop from the latest census (counted every half second by its own
    thread, :mod:`solver_service.jobs.census`): no trip through the thread pool, so a crowd of
    clients keeping that pool busy does not delay it (issue 26). A census older than
    ``stale_s`` (10 s) means the database does not answer: 503.
    """
    count = census.latest()
    if count is None:
        age = census.age_s()
        since = "ever" if age is None else f"{age:.0f} s"
        raise HTTPException(503, f"the job database has not answered for {since}")
    return Health(
        status="ok", executor=runner.executor.description, queued=count.queued, running=count.running
    )


@router.get("/v1/version", response_model=Version)
def version(runner: RunnerDep) -> Version:
    """Service and document format versions."""
    from shared.documents.mesh_document import FORMAT, SUPPORTED_VERSIONS

    formats = {FORMAT: list(SUPPORTED_VERSIONS)}
    for module in ("shared.documents.simulation_request", "shared.documents.solution_document"):
        try:
            mod = __import__(module, fromlist=["FORMAT"])
            formats[mod.FORMAT] = list(getattr(mod, "SUPPORTED_VERSIONS", (1,)))
        except (ImportError, AttributeError):
            pass
    return Version(
        name="hermite-heart",
        version=__version__,
        api="v1",
        formats=formats,
        executor=f"{runner.executor.description}; python {platform.python_version()}",
    )

"""``/v1/sweeps``: one request plus a parameter grid → a group of jobs with a group status."""

from __future__ import annotations

import re
from collections import Counter
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query, Request, Response
from starlette.concurrency import run_in_threadpool

from shared.documents.errors import DocumentError
from solver_service.limits import Limits, check_request

from ..jobs import intake
from ..jobs.runner.runner import JobRunner
from ..jobs.store import ACTIVE, JobStore
from ..jobs.validator import Validator
from . import results
from .body import EXAMPLE_REQUEST, read_document
from .dependencies import IdPath, LimitsDep, RunnerDep, SettingsDep, StoreDep, ValidatorDep, WritableStoreDep
from .schemas import ErrorBody, SweepJob, SweepStatus

router = APIRouter(prefix="/v1/sweeps", tags=["sweeps"])
_INDEX = re.compile(r"\[(\d+)\]")  # list indices may be written a[0] as well as a.0

SWEEP_BODY = {
    "required": True,
    "content": {
        "application/json": {
            "schema": {
                "type": "object",
                "required": ["request", "grid"],
                "properties": {
                    "request": {"type": "object", "description": "a simulation request document"},
                    "grid": {
                        "type": "object",
                        "description": "{dotted field path: [values]}, e.g. "
                        '{"loads.0.value": [0.5, 1.0]} or, for a beat, '
                        '{"beat.active.contractility[0].scale": [1.0, 0.3]}; the cartesian product is run',
                        "additionalProperties": {"type": "array"},
                    },
                },
            },
            "example": {
                "request": EXAMPLE_REQUEST,
                "grid": {"loads.0.value": [0.5, 1.0, 1.5], "materials.0.parameters.mu": [5.0, 10.0]},
            },
        }
    },
}


def _create(
    data: dict[str, Any],
    store: JobStore,
    runner: JobRunner,
    validator: Validator,
    max_jobs: int,
    reuse: bool,
    max_queued: int,
    limits: Limits,
) -> str:
    extra = sorted(set(data) - {"request", "grid"})
    if extra:
        raise DocumentError(extra[0], "unknown field; a sweep is {request, grid}")
    if not isinstance(data.get("request"), dict):
        raise DocumentError("request", "expected the simulation request document (an object)")
    try:
        check_request(data["request"], limits)  # before the grid multiplies it
    except DocumentError as exc:
        raise DocumentError(f"request.{exc.path}", exc.message) from None
    base = intake.resolve_mesh(data["request"], store)
    grid = data.get("grid")
    if isinstance(grid, dict):  # "beat.active.contractility[0].scale" == "...contractility.0.scale"
        data["grid"] = grid = {_INDEX.sub(r".\1", str(k)): v for k, v in grid.items()}
    variants = intake.expand_grid(base, grid, max_jobs)
    intake.check_capacity(store, len(variants), max_queued)
    checked = validator.prepare_many([v for v, _ in variants])  # every point before queuing any
    prepared = []
    for i, (result, (_, chosen)) in enumerate(zip(checked, variants, strict=True)):
        if isinstance(result, DocumentError):
            raise DocumentError(f"grid[{i}] {chosen}: {result.path}", result.message)
        prepared.append((result, chosen))
    sweep_id = store.add_sweep(data["grid"])
    for p, chosen in prepared:
        job, needs_run = intake.submit(p, store, reuse=reuse, group_id=sweep_id, parameters=chosen)
        if needs_run:
            runner.enqueue(job.id)
    return sweep_id


def status(store: JobStore, sweep_id: str) -> SweepStatus:
    found = store.sweep(sweep_id)
    if found is None:
        raise HTTPException(404, f"no sweep with id {sweep_id}")
    grid, jobs = found
    counts = Counter(j.state for j in jobs)
    if any(counts[s] for s in ACTIVE):
        state = "running" if counts["running"] or counts["succeeded"] + counts["failed"] else "queued"
    elif counts["failed"]:
        state = "failed"
    elif jobs and counts["cancelled"] == len(jobs):
        state = "cancelled"
    else:
        state = "succeeded"
    return SweepStatus(
        id=sweep_id,
        state=state,  # type: ignore[arg-type]
        counts=dict(counts),
        grid=grid,
        summary_csv=f"/v1/sweeps/{sweep_id}/summary.csv",
        jobs=[
            SweepJob(
                id=j.id,
                state=j.state,  # type: ignore[arg-type]
                parameters=j.parameters or {},
                url=f"/v1/simulations/{j.id}",
            )
            for j in jobs
        ],
    )


@router.post(
    "",
    status_code=202,
    response_model=SweepStatus,
    responses={422: {"model": ErrorBody}},
    openapi_extra={"requestBody": SWEEP_BODY},
)
async def create_sweep(
    request: Request,
    response: Response,
    store: WritableStoreDep,
    runner: RunnerDep,
    settings: SettingsDep,
    validator: ValidatorDep,
    limits: LimitsDep,
    reuse: Annotated[bool, Query(description="reuse identical finished results")] = True,
) -> SweepStatus:
    """Validate every grid point, then queue them all as one group; 202 with the group status."""
    data = await read_document(request, limits)
    sweep_id = await validator.in_thread(  # validates every point: a long wait
        _create,
        data,
        store,
        runner,
        validator,
        settings.max_sweep_jobs,
        reuse and settings.reuse_results,
        settings.max_queued,
        limits,
    )
    response.headers["Location"] = f"/v1/sweeps/{sweep_id}"
    return await run_in_threadpool(status, store, sweep_id)


@router.get("/{sweep_id}", response_model=SweepStatus, responses={404: {"model": ErrorBody}})
def sweep_status(sweep_id: IdPath, store: StoreDep) -> SweepStatus:
    """Group state, counts per state, and each job with its grid values."""
    return status(store, sweep_id)


@router.get(
    "/{sweep_id}/summary.csv",
    responses={404: {"model": ErrorBody}, 200: {"content": {"text/csv": {}}}},
)
def sweep_summary(sweep_id: IdPath, store: StoreDep) -> Response:
    """One row per job: grid values, state, and cavity volumes (mm³) and probe positions (mm) at
    its last converged step (the whole sweep as one table)."""
    found = store.sweep(sweep_id)
    if found is None:
        raise HTTPException(404, f"no sweep with id {sweep_id}")
    grid, jobs = found
    return Response(results.sweep_csv(store, jobs, grid), media_type="text/csv")

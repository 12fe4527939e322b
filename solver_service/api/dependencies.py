"""Typed dependencies: the store, runner and settings live on ``app.state`` (set by create_app).

Routes receive them as ``Annotated`` parameters (house-style.md habit 13), so tests can swap
them with ``app.dependency_overrides`` and nothing is a module global.

The getters are ``async def``: FastAPI runs a plain ``def`` dependency in the thread pool, and
an attribute read is not worth a trip there and back (issue 26: under a crowd of 30 clients
each trip waits for the event loop and the GIL twice; ``/healthz`` made four of them).
"""

from __future__ import annotations

from typing import Annotated, cast

from fastapi import Depends, HTTPException, Path, Request
from starlette.concurrency import run_in_threadpool

from solver_service.limits import Limits

from ..jobs import storage
from ..jobs.census import JobCensus
from ..jobs.runner.runner import JobRunner
from ..jobs.store import Job, JobStore
from ..jobs.validator import Validator
from ..settings import Settings

ID_PATTERN = r"^[0-9a-f]{32}$"
ID_DOC = "a job, mesh or sweep id: 32 lowercase hex digits, as returned by the service"


async def get_store(request: Request) -> JobStore:
    return cast(JobStore, request.app.state.store)


async def get_runner(request: Request) -> JobRunner:
    return cast(JobRunner, request.app.state.runner)


async def get_validator(request: Request) -> Validator:
    return cast(Validator, request.app.state.validator)


async def get_census(request: Request) -> JobCensus:
    return cast(JobCensus, request.app.state.census)


async def get_limits(request: Request) -> Limits:
    return cast(Limits, request.app.state.limits)


async def get_settings(request: Request) -> Settings:
    return cast(Settings, request.app.state.settings)


StoreDep = Annotated[JobStore, Depends(get_store)]
RunnerDep = Annotated[JobRunner, Depends(get_runner)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
ValidatorDep = Annotated[Validator, Depends(get_validator)]
LimitsDep = Annotated[Limits, Depends(get_limits)]
CensusDep = Annotated[JobCensus, Depends(get_census)]


async def writable_store(store: StoreDep, settings: SettingsDep) -> JobStore:
    """The store, once its directory is writable with room to spare (else 507 or 503)."""
    await run_in_threadpool(storage.check, store.root, settings.min_free_bytes)  # disk calls
    return store


# For the routes that store something (uploads, submissions): refused before the body is read.
WritableStoreDep = Annotated[JobStore, Depends(writable_store)]
IdPath = Annotated[str, Path(pattern=ID_PATTERN, description=ID_DOC, min_length=32, max_length=32)]


async def existing_job(job_id: IdPath, store: StoreDep) -> Job:
    job = await run_in_threadpool(store.get, job_id)
    if job is None:
        raise HTTPException(404, f"no simulation with id {job_id}")
    return job


JobDep = Annotated[Job, Depends(existing_job)]

"""``create_app(settings)``: the FastAPI application of the solver service; includes routers, nothing else.

The store, executor and runner are made in the lifespan (so nothing starts at import) and
kept on ``app.state`` for the typed dependencies of :mod:`solver_service.api.dependencies`.
On start, jobs left active by a crash are re-queued (:meth:`JobRunner.start`).
"""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

import anyio.to_thread
from fastapi import FastAPI

from . import __version__
from .api import errors, health, meshes, simulations, sweeps
from .api.body import BodyDecoder
from .api.middleware import BearerToken, BodyLimit, HeaderLimit
from .jobs.census import JobCensus
from .jobs.runner.executor import make_executor
from .jobs.runner.runner import JobRunner
from .jobs.store import JobStore
from .jobs.validator import Validator
from .settings import Settings

log = logging.getLogger("hermite_heart.service")


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        # A few threads for the routes' short blocking work: each extra runnable thread takes
        # the GIL from the event loop in turn (issue 26: 30 clients kept 30 busy); validation
        # waits have their own threads (Validator.in_thread).
        anyio.to_thread.current_default_thread_limiter().total_tokens = settings.api_threads
        store = JobStore(settings.data_dir)
        runner = JobRunner(store, max_job_s=settings.max_job_s)
        runner.attach(
            make_executor(
                settings.workers,
                settings.dask_scheduler,
                store.root,
                runner.on_event,
                checkpoint_s=settings.checkpoint_s,
                nice=settings.worker_nice,
                min_free_bytes=settings.min_free_bytes,
            )
        )
        validator = Validator(
            settings.validator_workers,
            settings.validation_timeout_s,
            settings.limits_value,
            fast_lane_elements=settings.validator_fast_lane_elements,
        )
        app.state.settings, app.state.store, app.state.runner = settings, store, runner
        app.state.validator = validator
        app.state.decoder = BodyDecoder(
            settings.decoder_workers, settings.inline_decode_bytes, nice=settings.decoder_nice
        )
        app.state.limits = settings.limits_value
        app.state.census = JobCensus(store).start()
        resumed = runner.start()
        log.info(
            "hermite-heart service: %s, data in %s, %d job(s) re-queued",
            runner.executor.description,
            store.root,
            len(resumed),
        )
        try:
            yield
        finally:
            app.state.census.stop()
            validator.shutdown()
            app.state.decoder.shutdown()
            runner.shutdown()
            store.close()

    app = FastAPI(
        title="Hermite Heart solver service",
        version=__version__,
        lifespan=lifespan,
        description="Submit cubic-Hermite heart simulations, follow their progress, fetch results.",
    )
    errors.install(app)
    for module in (health, meshes, simulations, sweeps):
        app.include_router(module.router)
    # Added innermost first: header limits, then the token, are checked before the body is read.
    app.add_middleware(BodyLimit, max_bytes=settings.max_body_bytes)
    if settings.token_value:
        app.add_middleware(BearerToken, token=settings.token_value)
    app.add_middleware(HeaderLimit, max_count=settings.max_headers, max_bytes=settings.max_header_bytes)
    return app

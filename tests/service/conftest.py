"""Fixtures: a real ``hermite-heart serve`` subprocess shared by the tests that do not restart it."""

from __future__ import annotations

import json

import pytest
from service_process import ServiceProcess


@pytest.fixture(scope="session")
def service(tmp_path_factory: pytest.TempPathFactory):
    """A shared service (2 local workers) for tests that do not restart it."""
    svc = ServiceProcess(
        tmp_path_factory.mktemp("service") / "data",
        env={
            "HERMITE_HEART_MAX_BODY_BYTES": str(8 * 1024 * 1024),
            # NPZ bodies may inflate to 32 MiB (the bad-input corpus sends a 48 MiB zip bomb).
            "HERMITE_HEART_LIMITS": json.dumps({"max_npz_bytes": 32 * 1024 * 1024}),
        },
    ).start()
    yield svc
    svc.stop()


@pytest.fixture()
def client(service: ServiceProcess):
    with service.client() as c:
        yield c

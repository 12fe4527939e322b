"""A real service for the tests: ``hermite-heart serve`` in a subprocess on a free loopback port.

Nothing is mocked: the server is uvicorn, the store a SQLite file in a temporary directory,
solves run in the real process pool (or a Dask LocalCluster) with the real solver.
"""

from __future__ import annotations

import functools
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx

from shared.service_client import ServiceClient

ROOT = Path(__file__).resolve().parents[2]
TOKEN = "test-token-0123456789abcdef"


class Client(ServiceClient):
    """The one client, plus ``http``: a raw httpx client on the same service for the tests that
    check the wire itself (status codes, headers, query parameters the client never sends)."""

    @functools.cached_property
    def http(self) -> httpx.Client:
        headers = {"Authorization": f"Bearer {self.token}"} if self.token else {}
        return httpx.Client(base_url=self.base_url, headers=headers, timeout=self.timeout_s)

    def close(self) -> None:
        if "http" in self.__dict__:
            self.http.close()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class ServiceProcess:
    """One ``hermite-heart serve`` process; restartable on the same data directory and port."""

    def __init__(
        self,
        data_dir: Path,
        *,
        workers: int = 2,
        token: str | None = None,
        dask_scheduler: str | None = None,
        env: dict[str, str] | None = None,
        host: str | None = None,
    ) -> None:
        self.host = host
        self.data_dir = data_dir
        self.port = free_port()
        self.workers = workers
        self.token = token
        self.dask_scheduler = dask_scheduler
        self.env = env or {}
        self.proc: subprocess.Popen[bytes] | None = None
        self.log = data_dir.parent / f"serve-{self.port}.log"

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def client(self, *, timeout_s: float = 60.0) -> Client:
        return Client(self.url, token=self.token, timeout_s=timeout_s)

    def start(self, timeout_s: float = 60.0) -> ServiceProcess:
        cmd = [
            sys.executable,
            "-m",
            "solver_service",
            "serve",
            "--port",
            str(self.port),
            "--data-dir",
            str(self.data_dir),
            "--workers",
            str(self.workers),
            "--log-level",
            "warning",
        ]
        if self.host:
            cmd += ["--host", self.host]
        if self.token:
            cmd += ["--token", self.token]
        if self.dask_scheduler:
            cmd += ["--dask-scheduler", self.dask_scheduler]
        env = {**os.environ, "PYTHONPATH": str(ROOT), **self.env}
        with open(self.log, "ab") as log:
            self.proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
        headers = {"Authorization": f"Bearer {self.token}"} if self.token else {}
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(
                    f"the service exited ({self.proc.returncode}):\n{self.log.read_text()[-3000:]}"
                )
            try:
                if httpx.get(f"{self.url}/healthz", headers=headers, timeout=2).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        raise RuntimeError(
            f"the service did not answer within {timeout_s} s:\n{self.log.read_text()[-3000:]}"
        )

    def kill(self, sig: int = signal.SIGKILL) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()

    def stop(self) -> None:
        self.kill(signal.SIGTERM)


def inflation_request(
    *,
    pressure: float = 0.5,
    steps: int = 2,
    circumferential: int = 4,
    longitudinal: int = 1,
    quadrature: int = 3,
) -> dict:
    """A small LV inflation (coarse Land ellipsoid, neo-Hookean, fixed base) as a plain dict."""
    from shared.documents.document_files import to_jsonable
    from shared.templates import lv_ellipsoid

    mesh = lv_ellipsoid(circumferential=circumferential, longitudinal=longitudinal)
    return {
        "format": "hermite-heart-simulation-request",
        "version": 1,
        "mesh": to_jsonable(mesh.to_dict()),
        "materials": [{"element_set": None, "model": "neo_hookean", "parameters": {"mu": 10.0}}],
        "incompressibility": {"method": "penalty", "bulk_modulus": 500.0},
        "loads": [{"type": "pressure", "face_set": "endocardium", "value": pressure}],
        "constraints": [{"face_set": "base", "components": [0, 1, 2]}],
        "load_steps": {"count": steps, "max_cuts": 4},
        "probes": [{"name": "equator_mid", "point": [8.5, 0.0, 0.0]}],
        "quadrature": {"order": quadrature},
    }

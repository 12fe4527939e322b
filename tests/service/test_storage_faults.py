"""A full or read-only data directory against the real server (issue 26, findings 1 and 2).

The faults are real: the data directory is a small tmpfs filled to the last byte, and a
read-only tmpfs mounted over its ``requests/`` folder (root ignores file modes, not a read-only
mount). Both need root and ``mount``; elsewhere the tests are skipped.
"""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import httpx
import pytest
from service_process import ServiceProcess, inflation_request

from shared.documents.document_files import loads_npz
from shared.documents.solution_document import SolutionDocument


def _mount(target: Path, *options: str) -> None:
    target.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", ",".join(options), "tmpfs", str(target)], capture_output=True
    )
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")


def _umount(target: Path) -> None:
    subprocess.run(["umount", "-l", str(target)], capture_output=True)


@pytest.fixture()
def disk(tmp_path):
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    target = tmp_path / "disk"
    _mount(target, "size=16m")
    yield target
    _umount(target)


def _fill(path: Path) -> Path:
    """Fill the file system of ``path`` to its last byte; returns the filler file."""
    filler = path / "filler"
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT, 0o600)
    try:
        for block in (1 << 16, 512, 1):
            try:
                while True:
                    os.write(fd, b"\0" * block)
            except OSError:
                pass
    finally:
        os.close(fd)
    return filler


def _tmp_files(root: Path) -> list[Path]:
    return [p for p in root.rglob("*.tmp")]


def test_a_full_disk_fails_the_job_keeps_its_steps_and_refuses_submissions(disk):
    svc = ServiceProcess(
        disk,
        workers=1,
        env={"HERMITE_HEART_MIN_FREE_BYTES": str(256 * 1024), "HERMITE_HEART_CHECKPOINT_S": "0.3"},
    )
    svc.start()
    try:
        with httpx.Client(base_url=svc.url, timeout=60) as http:
            job = http.post(
                "/v1/simulations",
                json=inflation_request(pressure=0.351, steps=400),
                params={"reuse": "false"},
            ).json()["id"]
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:  # solving, with a checkpoint written
                step = (http.get(f"/v1/simulations/{job}").json()["progress"] or {}).get("step", 0)
                if step >= 3 and (disk / "checkpoints" / f"{job}.npz").exists():
                    break
                time.sleep(0.1)
            filler = _fill(disk)
            # Finding 2: a submission now is a 507 with a sentence, not an opaque 500 ...
            r = http.post("/v1/simulations", json=inflation_request(pressure=0.352, steps=1))
            assert r.status_code == 507, r.text
            assert "no space left" in r.json()["detail"] and r.headers["retry-after"]
            # ... and the client's next request on the same pooled connection is answered.
            assert http.get("/healthz").status_code == 200
            time.sleep(2.0)  # several checkpoint intervals on the full disk
            filler.unlink()
            # Finding 1: the job does not stay running; once the disk takes it (within
            # seconds, not at a restart) it is failed with its reason and its steps.
            deadline = time.monotonic() + 20
            while time.monotonic() < deadline:
                status = http.get(f"/v1/simulations/{job}").json()
                if status["state"] not in ("queued", "running"):
                    break
                time.sleep(0.2)
            assert status["state"] == "failed", status
            assert status["failure"]["reason"] == "no space", status["failure"]
            assert "converged steps" in status["failure"]["message"]
            doc = SolutionDocument.from_dict(
                loads_npz(
                    http.get(f"/v1/simulations/{job}/result", headers={"Accept": "application/x-npz"}).content
                )
            )
            assert doc.outcome == "failed" and 3 <= doc.n_steps < 400
            assert _tmp_files(disk) == []  # no half-written temporary file left behind
            assert not (disk / "checkpoints" / f"{job}.npz").exists()
            # With space back, submissions are accepted again.
            again = http.post("/v1/simulations", json=inflation_request(pressure=0.353, steps=1))
            assert again.status_code == 202, again.text
    finally:
        svc.stop()


def test_a_read_only_data_directory_is_a_503_and_the_connection_survives(tmp_path):
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    svc = ServiceProcess(tmp_path / "data", workers=1).start()
    requests = tmp_path / "data" / "requests"
    try:
        with httpx.Client(base_url=svc.url, timeout=60) as http:
            _mount(requests, "size=1m", "ro")
            try:
                r = http.post("/v1/simulations", json=inflation_request(pressure=0.354, steps=1))
                assert r.status_code == 503, r.text
                assert "read-only" in r.json()["detail"]
                assert http.get("/healthz").status_code == 200  # same pooled connection
            finally:
                _umount(requests)
            ok = http.post("/v1/simulations", json=inflation_request(pressure=0.354, steps=1))
            assert ok.status_code == 202, ok.text
            assert _tmp_files(tmp_path / "data") == []
    finally:
        svc.stop()

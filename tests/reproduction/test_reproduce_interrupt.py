"""``hermite-heart reproduce``'s progress and Ctrl-C (issue 22): in a log (stderr a pipe) each case
writes a line when its time loop starts; the first Ctrl-C stops both cases after their current
time step (the workers and the queue's manager ignore SIGINT, the main process asks them to stop),
and the command exits 130 with one line, no traceback. Benchmark: the coarse biventricular cases
need a minute or more before their time loops start.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.benchmark
ROOT = Path(__file__).resolve().parents[2]


def test_ctrl_c_stops_both_cases_and_exits_130(tmp_path):
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "solver_service",
            "reproduce",
            "jafari2019",
            "--mesh",
            "biventricular",
            "--quick",
            "--no-unloading-check",
            "--out",
            str(tmp_path),
        ],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    seen: list[str] = []
    try:
        deadline = time.monotonic() + 1800
        while time.monotonic() < deadline:
            line = proc.stderr.readline()
            if not line:
                break
            seen.append(line)
            text = "".join(seen)
            if "[healthy] beat 1/1 started" in text and "[infarct] beat 1/1 started" in text:
                break
        text = "".join(seen)
        assert "[healthy] beat 1/1 started" in text and "[infarct] beat 1/1 started" in text, text[-3000:]
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        _, rest = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
    stderr = "".join(seen) + rest
    assert proc.returncode == 130, stderr[-3000:]
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr
    # both cases stopped between time steps, well before their beat's end, and kept their part
    assert "[healthy] cancelled after" in stderr and "[infarct] cancelled after" in stderr
    assert "interrupted: no completed beat" in stderr
    assert (tmp_path / "healthy.npz").stat().st_size > 0 and (tmp_path / "infarct.npz").stat().st_size > 0

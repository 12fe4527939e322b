"""202 latency of valid submissions while three hostile clients are refused (issue 14).

Starts a real ``hermite-heart serve`` (2 solver workers, 2 validators) on a free loopback
port and submits ``--valid`` small valid requests one after another, first alone (baseline),
then while three clients keep posting hostile documents (huge declared sizes, 900-deep
nesting, huge counts; tests/service/hostile.py). Prints the valid 202 latencies (p50, max)
and, per hostile class, how many answers came back, their statuses and their latency.

    PYTHONPATH=. python benchmarks/hostile_latency.py [--valid 10]

Before issue 14 the ``n_nodes = 10**9`` submission alone took 23–31 s to refuse and every
valid submission behind it waited as long; the deep one was a 500 and the huge count a 202.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "service"))
from hostile import measure
from service_process import ServiceProcess


def _summary(latencies: list[float]) -> str:
    return (
        f"n={len(latencies)}  p50 {statistics.median(latencies) * 1e3:7.1f} ms  "
        f"max {max(latencies) * 1e3:7.1f} ms"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--valid", type=int, default=10, help="valid submissions per phase")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        svc = ServiceProcess(Path(tmp) / "data", workers=2).start()
        try:
            measure(svc.url, 2, hostile=False, pressure0=0.9)  # warm the validators up
            alone = measure(svc.url, args.valid, hostile=False, pressure0=0.2)
            attacked = measure(svc.url, args.valid, hostile=True, pressure0=0.5)
        finally:
            svc.stop()
    print("valid submissions, 202 latency")
    for label, out in (("alone", alone), ("under attack", attacked)):
        print(f"  {label:20s} {_summary(out.valid_latency_s)}  statuses {sorted(set(out.valid_status))}")
    print("hostile submissions while the valid ones ran")
    for name, answers in attacked.hostile.items():
        statuses = sorted({s for s, _ in answers})
        print(f"  {name:20s} {_summary([t for _, t in answers])}  statuses {statuses}")
    ok = all(s == 202 for s in attacked.valid_status) and all(
        400 <= s < 500 for answers in attacked.hostile.values() for s, _ in answers
    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

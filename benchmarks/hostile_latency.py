"""202 latency of valid submissions while hostile clients are refused (issues 14 and 26).

Starts a real ``hermite-heart serve`` (2 solver workers, 2 validators) on a free loopback
port and submits ``--valid`` small valid requests one after another, first alone (baseline),
then while three clients keep posting hostile documents (huge declared sizes, 900-deep
nesting, huge counts; tests/service/hostile.py). Prints the valid 202 latencies (p50, max)
and, per hostile class, how many answers came back, their statuses and their latency.

    PYTHONPATH=. python benchmarks/hostile_latency.py [--valid 10]

Before issue 14 the ``n_nodes = 10**9`` submission alone took 23–31 s to refuse and every
valid submission behind it waited as long; the deep one was a 500 and the huge count a 202.

Then (issue 26) the flood: while one client posts a 64 MB JSON body, another a zip-bomb NPZ
(0.2 MB inflating to 200 MB) and ``--clients`` more (30) cycle through hostile documents and
status requests, a probe requests ``/healthz`` every 20 ms and ``--valid`` (40) valid requests
are submitted 0.2 s apart; it prints the p50/p99/max of both (first for the crowd alone, the
baseline) and fails unless ``/healthz`` p99 < 100 ms and the valid submissions' p99 < 1 s.
The attackers, the probe and the valid submitter are three processes: timed in the attackers'
process, the probe also measured its own wait for that process's GIL. Before issue 26 the
bodies were decoded on the event loop: ``/healthz`` stalled up to 21 s and a valid
submission took up to 40 s.

    PYTHONPATH=. python benchmarks/hostile_latency.py --flood-only
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "service"))
from hostile import flood, measure, p99
from service_process import ServiceProcess


def _summary(latencies: list[float]) -> str:
    return (
        f"n={len(latencies)}  p50 {statistics.median(latencies) * 1e3:7.1f} ms  "
        f"max {max(latencies) * 1e3:7.1f} ms"
    )


def _quantiles(latencies: list[float]) -> str:
    return (
        f"n={len(latencies)}  p50 {statistics.median(latencies) * 1e3:7.1f} ms  "
        f"p99 {p99(latencies) * 1e3:7.1f} ms  max {max(latencies) * 1e3:7.1f} ms"
    )


def _flood(url: str, args: argparse.Namespace, big: bool = True) -> bool:
    size = args.big_mb << 20 if big else 0
    out = flood(url, valid=args.valid, clients=args.clients, big_bytes=size, bomb_bytes=(200 << 20) * big)
    if big:
        print(
            f"the flood: a {args.big_mb} MB JSON body, a zip-bomb NPZ (200 MB inflated), "
            f"{args.clients} clients"
        )
    else:
        print(f"the crowd alone (baseline): {args.clients} clients, no big bodies")
    print(f"  /healthz every 20 ms   {_quantiles(out.healthz_s)}")
    print(f"  valid submissions      {_quantiles(out.valid_s)}  statuses {sorted(set(out.valid_status))}")
    for name in ("big JSON", "zip bomb"):
        answers = out.hostile.get(name, [])
        statuses = sorted({s for s, _ in answers})
        print(
            f"  {name:20s}   answers {len(answers)}  statuses {statuses}  "
            f"max {max((t for _, t in answers), default=0) * 1e3:8.1f} ms"
        )
    crowd = [s for name, a in out.hostile.items() if name.startswith("client") for s, _ in a]
    print(f"  {args.clients} clients            answers {len(crowd)}  statuses {sorted(set(crowd))}")
    worst = max((s for a in out.hostile.values() for s, _ in a), default=0)
    broken = sum(s == 0 for a in out.hostile.values() for s, _ in a) + out.valid_status.count(0)
    if broken:
        print(f"  connections broken (reset or timed out): {broken}")
    ok = p99(out.healthz_s) < 0.1 and p99(out.valid_s) < 1.0 and set(out.valid_status) == {202}
    print(f"  /healthz p99 < 100 ms and valid p99 < 1 s: {ok}; no answer >= 500: {worst < 500}")
    return ok and worst < 500 and not broken


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--valid", type=int, default=40, help="valid submissions per phase")
    ap.add_argument("--clients", type=int, default=30, help="crowd clients in the flood")
    ap.add_argument("--big-mb", type=int, default=64, help="size of the big JSON body (MB)")
    ap.add_argument("--flood-only", action="store_true", help="only the issue-26 flood")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        svc = ServiceProcess(Path(tmp) / "data", workers=2).start()
        try:
            measure(svc.url, 2, hostile=False, pressure0=0.9)  # warm the validators up
            if args.flood_only:
                _flood(svc.url, args, big=False)
                return 0 if _flood(svc.url, args) else 1
            alone = measure(svc.url, args.valid, hostile=False, pressure0=0.2)
            attacked = measure(svc.url, args.valid, hostile=True, pressure0=0.5)
            flooded = _flood(svc.url, args)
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
    return 0 if ok and flooded else 1


if __name__ == "__main__":
    sys.exit(main())

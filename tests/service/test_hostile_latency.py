"""A valid submission's 202 stays under 1 s while three hostile submissions are being refused."""

from __future__ import annotations

import statistics

from hostile import flood, measure, p99


def test_valid_submissions_are_not_delayed_by_hostile_ones(service):
    measure(service.url, 1, hostile=False, pressure0=0.6)  # a fresh service: warm it up first
    out = measure(service.url, 5, pressure0=0.61)
    assert out.valid_status == [202] * 5
    # Before issue 14 one n_nodes = 10**9 submission took 23-31 s to refuse and held every
    # valid one behind it; now the hostile ones are refused by the cheap checks in the API
    # process (milliseconds) and never take a validator. Measured on the loaded 2-core
    # machine: max 0.39 s under attack, 0.25 s alone (benchmarks/hostile_latency.py).
    assert max(out.valid_latency_s) < 1.0, out.valid_latency_s
    for name, answers in out.hostile.items():
        assert answers, name  # the attack was under way
        assert {status for status, _ in answers} == {422}, (name, answers[:3])


def test_big_bodies_do_not_stall_the_event_loop(service):
    # Issue 26: bodies were decoded on the event loop; a 64 MB JSON stalled /healthz up to 21 s
    # and a valid submission up to 40 s. The short variant of benchmarks/hostile_latency.py's
    # flood, against the test service (8 MiB body limit, 32 MiB NPZ limit): a 7 MB JSON body
    # (over the inline size: decoded in the helper process), a zip bomb inflating to 30 MB
    # (every NPZ is read there) and 2 more clients. Measured at load average 22 on the 2-core
    # machine: 9d2aa3b gave /healthz p50 1.29 s, p99 5.6 s and valid submissions up to 7.5 s;
    # now p50 0.07 s, p99 0.43 s, valid at most 0.53 s (0.05 s, 0.24 s and 0.7 s without the
    # big bodies). The bounds sit between the two, so a decode on the loop fails them.
    out = flood(service.url, valid=4, big_bytes=7 << 20, bomb_bytes=30 << 20, clients=2, pressure0=0.81)
    assert out.valid_status == [202] * 4
    assert out.hostile["big JSON"] and out.hostile["zip bomb"]  # the attack was under way
    assert {s for s, _ in out.hostile["big JSON"]} == {422}
    assert {s for s, _ in out.hostile["zip bomb"]} == {422}
    assert all(s < 500 for answers in out.hostile.values() for s, _ in answers)
    assert statistics.median(out.healthz_s) < 0.5, sorted(out.healthz_s)
    assert p99(out.healthz_s) < 1.5, sorted(out.healthz_s)[-5:]
    assert max(out.valid_s) < 3.0, out.valid_s


def test_healthz_does_not_queue_behind_a_crowd(service):
    # Issue 26: 30 clients cycling through hostile documents and job listings kept the API's
    # thread pool busy, and /healthz made four trips through it (two sync dependencies, the
    # sync route, its response check), each a wait for the GIL behind the crowd's threads.
    # Measured with the probe in its own process, alternately against 79d5c7e, at load 15-19
    # on the 2-core machine: 79d5c7e p50 199-242 ms, p99 469-876 ms; now (answered on the
    # event loop from the job census) p50 11-18 ms, p99 73-88 ms. The bounds sit between the
    # two with room for a busier machine; a thread-pool trip per /healthz fails the median.
    out = flood(service.url, valid=4, big_bytes=0, bomb_bytes=0, clients=30, pressure0=0.91)
    assert out.valid_status == [202] * 4
    crowd = [s for name, answers in out.hostile.items() for s, _ in answers]
    assert len(crowd) > 100 and {200, 422} >= set(crowd), sorted(set(crowd))  # under way, no 5xx
    assert statistics.median(out.healthz_s) < 0.1, sorted(out.healthz_s)
    assert p99(out.healthz_s) < 0.5, sorted(out.healthz_s)[-5:]

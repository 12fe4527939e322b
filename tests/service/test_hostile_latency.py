"""A valid submission's 202 stays under 1 s while three hostile submissions are being refused."""

from __future__ import annotations

from hostile import measure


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

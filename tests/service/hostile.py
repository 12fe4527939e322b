"""Hostile submissions and the 202 latency of a valid one meanwhile (issue 14, "Done when").

Shared by ``tests/service/test_hostile_latency.py`` and ``benchmarks/hostile_latency.py``. Three
clients keep posting one hostile document each, as fast as they are answered:

* huge declared sizes: ``mesh.n_nodes = 10**9`` on a small mesh (took 23–31 s to refuse, and
  every submission behind it waited as long);
* deep nesting: ``metadata`` 900 lists deep (a ``RecursionError`` while pickling: a 500);
* huge counts: ``load_steps.count = 10**9`` (accepted, then ran for ever) and 10**30.

Meanwhile a fourth client submits valid requests one after another and records each 202's
latency. Every hostile answer must be a 4xx.
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, field

import httpx
from service_process import inflation_request


def hostile_bodies() -> dict[str, bytes]:
    base = inflation_request()
    sizes = json.loads(json.dumps(base))
    sizes["mesh"]["n_nodes"] = 10**9
    deep = json.dumps({**base, "metadata": "__DEEP__"}).replace('"__DEEP__"', "[" * 900 + "]" * 900)
    counts = {**base, "load_steps": {"count": 10**9, "max_cuts": 4}}
    return {
        "huge declared sizes": json.dumps(sizes).encode(),
        "deep nesting": deep.encode(),
        "huge counts": json.dumps(counts).encode(),
    }


@dataclass
class Outcome:
    valid_latency_s: list[float] = field(default_factory=list)
    valid_status: list[int] = field(default_factory=list)
    hostile: dict[str, list[tuple[int, float]]] = field(default_factory=dict)


def measure(url: str, valid: int = 8, *, hostile: bool = True, pressure0: float = 0.2) -> Outcome:
    """Submit ``valid`` distinct valid requests while (optionally) three hostile clients post."""
    out = Outcome()
    stop = threading.Event()
    bodies = hostile_bodies() if hostile else {}
    headers = {"Content-Type": "application/json"}

    def attack(name: str, body: bytes) -> None:
        answers: list[tuple[int, float]] = []
        out.hostile[name] = answers
        with httpx.Client(base_url=url, timeout=120) as http:
            while not stop.is_set():
                t0 = time.perf_counter()
                r = http.post("/v1/simulations", content=body, headers=headers)
                answers.append((r.status_code, time.perf_counter() - t0))

    threads = [threading.Thread(target=attack, args=item, daemon=True) for item in bodies.items()]
    for t in threads:
        t.start()
    time.sleep(0.5 if hostile else 0.0)  # the attack is under way before the first valid submission
    ids = []
    with httpx.Client(base_url=url, timeout=120) as http:
        for k in range(valid):
            body = inflation_request(pressure=pressure0 + 0.001 * k, steps=1)
            t0 = time.perf_counter()
            r = http.post("/v1/simulations", json=body, params={"reuse": "false"})
            out.valid_latency_s.append(time.perf_counter() - t0)
            out.valid_status.append(r.status_code)
            if r.status_code == 202:
                ids.append(r.json()["id"])
        stop.set()
        for t in threads:
            t.join(timeout=120)
        for job in ids:  # cancel the solves they queued; the measurement is the submission
            http.delete(f"/v1/simulations/{job}")
    return out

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
from typing import Any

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


# ---------------------------------------------------------------------- issue 26: the flood
def big_json(size: int) -> bytes:
    """A JSON body of about ``size`` bytes: a request whose ``metadata`` list is huge (422)."""
    head = b'{"format": "hermite-heart-simulation-request", "version": 1, "metadata": {"pad": ['
    item = b"0.123456789,"
    body = head + item * max(1, (size - len(head) - 3) // len(item))
    return body[:-1] + b"]}}"


def npz_bomb(inflated: int) -> bytes:
    """A small NPZ body (deflated zeros) declaring ``inflated`` bytes of array data."""
    import io
    import zipfile

    import numpy as np

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        doc = io.BytesIO()
        np.save(doc, np.asarray("{}"))
        zf.writestr("__document__.npy", doc.getvalue())
        with zf.open("zeros.npy", "w", force_zip64=True) as fh:
            header = io.BytesIO()
            np.lib.format.write_array_header_1_0(
                header, {"descr": "<f8", "fortran_order": False, "shape": (inflated // 8,)}
            )
            fh.write(header.getvalue())
            chunk = b"\0" * (1 << 20)
            left = inflated // 8 * 8
            while left > 0:
                fh.write(chunk[: min(left, len(chunk))])
                left -= len(chunk)
    return buf.getvalue()


def _status(http: httpx.Client, method: str, body: bytes | None, ctype: str | None) -> int:
    """The status of one hostile or crowd request; 0 when the connection broke."""
    try:
        if method == "GET":
            return http.get("/v1/simulations", params={"limit": 20}).status_code
        return http.post("/v1/simulations", content=body, headers={"Content-Type": ctype or ""}).status_code
    except httpx.HTTPError:
        return 0


@dataclass
class Flood:
    healthz_s: list[float] = field(default_factory=list)
    valid_s: list[float] = field(default_factory=list)
    valid_status: list[int] = field(default_factory=list)
    hostile: dict[str, list[tuple[int, float]]] = field(default_factory=dict)


def p99(values: list[float]) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))]


# Each role of the flood runs in its own process: a probe timed in the attackers' process
# would also time its own wait for that process's GIL behind 32 busy client threads, which is
# the benchmark's latency, not the service's.
def _attackers(
    url: str, big_bytes: int, bomb_bytes: int, clients: int, ready: Any, stop: Any, out: Any
) -> None:
    """The big bodies and the crowd, one thread each, until ``stop``; their answers into ``out``."""
    bodies = {}  # a size of 0 leaves that attacker out (a baseline)
    if big_bytes:
        bodies["big JSON"] = (big_json(big_bytes), "application/json")
    if bomb_bytes:
        bodies["zip bomb"] = (npz_bomb(bomb_bytes), "application/x-npz")
    small = [(b, "application/json") for b in hostile_bodies().values()]
    hostile: dict[str, list[tuple[int, float]]] = {}

    def post_loop(name: str, body: bytes, ctype: str) -> None:
        answers = hostile.setdefault(name, [])
        with httpx.Client(base_url=url, timeout=300) as http:
            while not stop.is_set():
                t0 = time.perf_counter()
                answers.append((_status(http, "POST", body, ctype), time.perf_counter() - t0))

    def crowd(k: int) -> None:
        answers = hostile.setdefault(f"client {k}", [])
        with httpx.Client(base_url=url, timeout=300) as http:
            i = k
            while not stop.is_set():
                t0 = time.perf_counter()
                if i % 2:
                    status = _status(http, "GET", None, None)
                else:
                    status = _status(http, "POST", *small[i % len(small)])
                answers.append((status, time.perf_counter() - t0))
                i += 1

    threads = [threading.Thread(target=post_loop, args=(n, b, c)) for n, (b, c) in bodies.items()]
    threads += [threading.Thread(target=crowd, args=(k,)) for k in range(clients)]
    for t in threads:
        t.start()
    ready.set()
    for t in threads:
        t.join()
    out.put(hostile)


def _probe(url: str, stop: Any, out: Any) -> None:
    """``GET /healthz`` every 20 ms until ``stop``; the latencies into ``out``."""
    latencies = []
    with httpx.Client(base_url=url, timeout=300) as http:
        while not stop.is_set():
            t0 = time.perf_counter()
            try:
                http.get("/healthz")
            except httpx.HTTPError:  # a reset or a timeout counts as the time it took
                pass
            latencies.append(time.perf_counter() - t0)
            time.sleep(0.02)
    out.put(latencies)


def _submitter(url: str, valid: int, pressure0: float, out: Any) -> None:
    """``valid`` distinct valid submissions, 0.2 s apart; (latency, status, id) each into ``out``."""
    answers = []
    with httpx.Client(base_url=url, timeout=300) as http:
        for k in range(valid):
            body = inflation_request(pressure=pressure0 + 0.001 * k, steps=1)
            t0 = time.perf_counter()
            try:
                r = http.post("/v1/simulations", json=body, params={"reuse": "false"})
            except httpx.HTTPError:  # a reset connection: status 0
                answers.append((time.perf_counter() - t0, 0, None))
                continue
            job = r.json()["id"] if r.status_code == 202 else None
            answers.append((time.perf_counter() - t0, r.status_code, job))
            time.sleep(0.2)
    out.put(answers)


def flood(
    url: str,
    *,
    valid: int = 10,
    big_bytes: int = 64 * 1024 * 1024,
    bomb_bytes: int = 200 * 1024 * 1024,
    clients: int = 30,
    pressure0: float = 0.7,
) -> Flood:
    """``valid`` distinct valid submissions and a ``/healthz`` probe every 20 ms while a client
    posts a ``big_bytes`` JSON body, another a zip-bomb NPZ inflating to ``bomb_bytes``, and
    ``clients`` more cycle through the hostile documents above and status requests.

    The attackers, the probe and the valid submissions run in three processes (spawned), so
    that each latency is the service's and not a wait for the client's own GIL.
    """
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    ready, stop = ctx.Event(), ctx.Event()
    hostile_q, probe_q, valid_q = ctx.Queue(), ctx.Queue(), ctx.Queue()
    attackers = ctx.Process(
        target=_attackers, args=(url, big_bytes, bomb_bytes, clients, ready, stop, hostile_q)
    )
    attackers.start()
    if not ready.wait(timeout=120):
        raise RuntimeError("the attackers' process did not start")
    probe = ctx.Process(target=_probe, args=(url, stop, probe_q))
    probe.start()
    time.sleep(1.0)  # the big bodies are on their way before the first valid submission
    submitter = ctx.Process(target=_submitter, args=(url, valid, pressure0, valid_q))
    submitter.start()
    answers = valid_q.get(timeout=300 + 30 * valid)  # before join: a full pipe would block the child
    submitter.join()
    stop.set()
    out = Flood(healthz_s=probe_q.get(timeout=330), hostile=hostile_q.get(timeout=330))
    probe.join()
    attackers.join()
    out.valid_s = [t for t, _, _ in answers]
    out.valid_status = [s for _, s, _ in answers]
    with httpx.Client(base_url=url, timeout=300) as http:
        for _, _, job in answers:  # cancel the solves they queued; the measurement is the submission
            if job is not None:
                http.delete(f"/v1/simulations/{job}")
    return out

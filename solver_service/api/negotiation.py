"""Content negotiation by ``Accept`` with q-values (RFC 9110 §12.5.1).

The most specific media range that matches an offer gives its quality (``type/subtype`` over
``type/*`` over ``*/*``); ``q=0`` means "not acceptable", so ``Accept: application/x-npz;q=0``
never gets NPZ. Among acceptable offers the highest q wins, ties going to the server's order.
"""

from __future__ import annotations

import re

_QVALUE = re.compile(r"0(?:\.[0-9]{0,3})?|1(?:\.0{0,3})?")


def _qvalue(text: str, media: str) -> float:
    """A weight by RFC 9110 §12.4.2 (``0`` to ``1``, three decimals at most); else ``ValueError``.

    A malformed weight used to count as ``q=0`` and gave a 406 that blamed the offers
    (issue 26); it is the header that is wrong, so the client gets a 400 saying so.
    """
    if not _QVALUE.fullmatch(text):
        raise ValueError(
            f"malformed Accept header: q={text[:40]!r} for {media[:80]!r} is not a weight from 0 to 1"
        )
    return float(text)


def _ranges(accept: str) -> list[tuple[str, float]]:
    out = []
    for part in accept.split(",")[:64]:  # a header of thousands of ranges is not a preference
        media, *params = part.split(";")
        media = media.strip().lower()
        if "/" not in media:
            continue
        q = 1.0
        for p in params:
            key, _, value = p.partition("=")
            if key.strip().lower() == "q":
                q = _qvalue(value.strip(), media)
        out.append((media, q))
    return out


def choose(accept: str | None, offers: list[str]) -> str | None:
    """The offer to send for ``accept``, or None when none is acceptable (406).

    Raises ``ValueError`` for a malformed q-value (the route answers 400).

    >>> choose("application/x-npz;q=0, */*;q=0.1", ["application/json", "application/x-npz"])
    'application/json'
    >>> choose("application/x-npz;q=0", ["application/json", "application/x-npz"]) is None
    True
    >>> choose("application/*;q=0.5, application/x-npz", ["application/json", "application/x-npz"])
    'application/x-npz'
    """
    if accept is None or not accept.strip():
        return offers[0]
    ranges = _ranges(accept)
    if not ranges:
        return offers[0]
    best: tuple[float, int] | None = None
    chosen = None
    for order, offer in enumerate(offers):
        kind = offer.split("/")[0]
        quality, specificity = None, -1
        for media, q in ranges:
            if media == offer:
                s = 2
            elif media == f"{kind}/*":
                s = 1
            elif media == "*/*":
                s = 0
            else:
                continue
            if s > specificity:
                quality, specificity = q, s
        if quality is not None and quality > 0 and (best is None or (quality, -order) > best):
            best, chosen = (quality, -order), offer
    return chosen

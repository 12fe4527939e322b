"""EX bases and value labels: what maps into the tricubic-Hermite space, and how.

The per-direction bases of zinc's element field templates (``c.Hermite``, ``l.Lagrange``,
``c.HermiteSerendipity``), the EX value labels and the map of one element's basis-function terms
onto the 64 tricubic element values (:func:`tricubic_terms`); see :mod:`shared.formats.ex_reader`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

#: EX value label -> project label (binary slot order, §1.2)
EX_LABELS = {
    "value": "x",
    "d/ds1": "d1",
    "d/ds2": "d2",
    "d2/ds1ds2": "d12",
    "d/ds3": "d3",
    "d2/ds1ds3": "d13",
    "d2/ds2ds3": "d23",
    "d3/ds1ds2ds3": "d123",
}
EX_OF_PROJECT = {p: ex for ex, p in EX_LABELS.items()}
#: per-direction basis names this importer maps into the tricubic-Hermite space
HERMITE, LINEAR, SERENDIPITY = "c.Hermite", "l.Lagrange", "c.HermiteSerendipity"


@dataclass
class Term:
    node: int  # local node, 1-based
    label: str  # project label
    version: int  # 0-based
    factors: tuple[int, ...]  # 0-based indices into the element's concatenated scale factors


def basis_factors(basis: str) -> list[str]:
    return basis.split("*")


def basis_kinds(basis: str) -> list[str] | None:
    """Per direction ``H`` (c.Hermite), ``L`` (l.Lagrange) or ``S`` (c.HermiteSerendipity), or
    None for a basis not mapped here: other factors (quadratic/cubic Lagrange, simplex), a
    serendipity group mixed with tensor Hermite directions, or a serendipity link list (the
    ``(2;3)`` on the group's first factor) that does not name exactly the other S directions."""
    facs = basis_factors(basis)
    if len(facs) != 3:
        return None
    kinds = [{HERMITE: "H", LINEAR: "L", SERENDIPITY: "S"}.get(f.split("(")[0]) for f in facs]
    if None in kinds:
        return None
    ser = [j for j in range(3) if kinds[j] == "S"]
    if ser:
        link = re.search(r"\(([\d;]+)\)", facs[ser[0]])
        linked = sorted(int(v) - 1 for v in link.group(1).split(";")) if link else []
        if len(ser) < 2 or "H" in kinds or linked != ser[1:]:
            return None
    return kinds  # type: ignore[return-value]


def n_functions(kinds: list[str]) -> int:
    """Basis functions of the element: per node 2^h (tensor Hermite) or 1 + s (serendipity)."""
    s = kinds.count("S")
    return 8 * (1 + s if s else 2 ** kinds.count("H"))


def tricubic_terms(basis: str, funcs: list[list[Term]]) -> list[list[tuple[Term, float]]]:
    """The 64 tricubic element values (corner-major, binary slot) as signed term lists.

    * A tensor Hermite direction carries its own derivative functions (zinc orders a node's
      functions xi1-fastest over the Hermite directions' derivative flags, like our slots).
    * A Lagrange-linear direction j: derivative slot = (slot without the j flag at the corner
      with bit j = 1) minus (the same at bit j = 0), the exact cubic-Hermite form of a linear
      function.
    * A serendipity group G (zinc's c.HermiteSerendipity: per node the value and d/dxi_j, j in G):
      its basis functions lie in the tricubic space (checked against zinc, tests/ex_import), with
      the cross derivatives at every corner ``d_K = Σ_{i∈K} D_{K∖i}(d_i) − (|K| − 1) D_K(x)`` for
      K ⊆ G, |K| ≥ 2, where ``D_T`` is the mixed difference over the directions T of the face
      through the corner (``D_1 g = g(ξ1 = 1) − g(ξ1 = 0)``, ``D_12 g = g11 − g10 − g01 + g00``).
    """
    kinds = basis_kinds(basis)
    assert kinds is not None
    herm = [j for j in range(3) if kinds[j] == "H"]
    ser = [j for j in range(3) if kinds[j] == "S"]
    per_node = (1 + len(ser)) if ser else 2 ** len(herm)
    Terms = list[tuple[Term, float]]

    def diff(g, c: int, dirs: list[int]) -> Terms:  # mixed difference D_dirs of g(corner) at c
        out: Terms = []
        for sub in range(1 << len(dirs)):
            corner, sign = c, 1.0
            for b, j in enumerate(dirs):
                if (sub >> b) & 1:
                    corner |= 1 << j
                else:
                    corner &= ~(1 << j)
                    sign = -sign
            out += [(t, sign * w) for t, w in g(corner)]
        return out

    def own(c: int, k: int) -> Terms:
        if not ser:
            f = sum(((k >> j) & 1) << h for h, j in enumerate(herm))
            return [(t, 1.0) for t in funcs[c * per_node + f]]
        K = [j for j in ser if (k >> j) & 1]
        if len(K) <= 1:
            f = 0 if not K else 1 + ser.index(K[0])
            return [(t, 1.0) for t in funcs[c * per_node + f]]
        out: Terms = []
        for i in K:
            rest = [j for j in K if j != i]
            out += diff(lambda cc, i=i: own(cc, 1 << i), c, rest)
        out += [(t, -(len(K) - 1) * w) for t, w in diff(lambda cc: own(cc, 0), c, K)]
        return out

    def val(c: int, k: int) -> Terms:
        for j in range(3):
            if kinds[j] == "L" and (k >> j) & 1:
                hi = val(c | (1 << j), k & ~(1 << j))
                lo = val(c & ~(1 << j), k & ~(1 << j))
                return hi + [(t, -w) for t, w in lo]
        return own(c, k)

    return [val(c, k) for c in range(8) for k in range(8)]

"""The report of an EX import: elements per basis, what was left out and why, element quality."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class ImportReport:
    """What the import did: elements per basis, what was left out and why, element quality.

    ``inverted`` lists the EX identifiers of elements whose det(dx/dxi) is <= 0 at one of the
    4 x 4 x 4 Gauss points (real scaffolds have a few); they are imported, not refused.
    """

    elements_per_basis: dict[str, int] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    region: str = "/"
    coordinate_field: str = ""
    ex_version: int = 0
    n_nodes: int = 0
    n_elements: int = 0
    min_scaled_jacobian: float = float("nan")
    inverted: list[int] = field(default_factory=list)
    sets: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict[str, object]:
        return {
            "ex_version": self.ex_version,
            "region": self.region,
            "coordinate_field": self.coordinate_field,
            "nodes": self.n_nodes,
            "elements": self.n_elements,
            "elements_per_basis": dict(self.elements_per_basis),
            "sets": dict(self.sets),
            "min_scaled_jacobian": self.min_scaled_jacobian,
            "inverted_elements": list(self.inverted),
            "notes": list(self.notes),
        }

    def format_text(self) -> str:
        lines = [
            f"EX Version {self.ex_version}, region {self.region}, field {self.coordinate_field!r}:",
            f"  {self.n_nodes} nodes, {self.n_elements} 3-D elements",
        ]
        lines += [f"  {n:6d} elements  {b}" for b, n in sorted(self.elements_per_basis.items())]
        lines.append("  sets: " + ", ".join(f"{k} {v}" for k, v in self.sets.items()))
        lines.append(f"  min scaled Jacobian {self.min_scaled_jacobian:.4g}")
        if self.inverted:
            lines.append(
                f"  WARNING: {len(self.inverted)} element(s) with det(dx/dxi) <= 0 at a Gauss point "
                f"(EX ids {self.inverted[:20]}{' ...' if len(self.inverted) > 20 else ''})"
            )
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)

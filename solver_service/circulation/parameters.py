"""R1 closed-loop parameters, ``../shared/docs/physiology.md`` §3.1 (units mmHg, mL, s).

Frozen dataclasses whose defaults are the §3.1 table; :meth:`R1Parameters.from_dict` applies a
nested override document (``{"heart_rate": 60, "lv": {"emin": 0.08}, "resistances": {"sys": 1.1}}``)
and raises :class:`~shared.documents.errors.DocumentError` naming the field path of an unknown key or an
invalid value.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, is_dataclass, replace
from typing import Any

from shared.documents.errors import DocumentError


@dataclass(frozen=True)
class Elastance:
    """Time-varying elastance chamber p = (emin + eact·φ(t))·(V − v0) (§3.1).

    ``emin``, ``eact`` in mmHg/mL; ``v0`` in mL; ``onset`` (tC), ``contraction`` (TC) and
    ``relaxation`` (TR) in s; the pulse φ is :func:`~.activation.activation`.
    """

    emin: float
    eact: float
    v0: float
    onset: float
    contraction: float
    relaxation: float


@dataclass(frozen=True)
class Vessel:
    """Linear compliance p = (V − v0)/compliance; ``compliance`` in mL/mmHg, ``v0`` in mL."""

    compliance: float
    v0: float


@dataclass(frozen=True)
class Resistances:
    """Resistances in mmHg·s/mL (§3.1): peripheral/venous beds and the valves' forward resistances."""

    sys: float = 1.05
    sven: float = 0.03
    pul: float = 0.08
    pven: float = 0.01
    av: float = 0.03
    mv: float = 0.008
    tv: float = 0.006
    pvv: float = 0.01


@dataclass(frozen=True)
class InitialState:
    """§3.1 initial state: chamber volumes (mL) and vessel pressures (mmHg); SV takes the remainder."""

    v_la: float = 70.0
    v_lv: float = 120.0
    v_ra: float = 70.0
    v_rv: float = 140.0
    p_sa: float = 80.0
    p_pa: float = 15.0
    p_pv: float = 9.0


@dataclass(frozen=True)
class R1Parameters:
    """The R1 model (§3.1) at ``heart_rate`` beats/min; ventricular onset at t = 0.

    Compartment order used by :mod:`.r1`: la, lv, sa, sv, ra, rv, pa, pv.
    """

    heart_rate: float = 75.0
    la: Elastance = field(default_factory=lambda: Elastance(0.15, 0.20, 10.0, -0.12, 0.10, 0.10))
    lv: Elastance = field(default_factory=lambda: Elastance(0.07, 2.4, 10.0, 0.0, 0.30, 0.15))
    ra: Elastance = field(default_factory=lambda: Elastance(0.10, 0.15, 10.0, -0.12, 0.10, 0.10))
    rv: Elastance = field(default_factory=lambda: Elastance(0.035, 0.55, 20.0, 0.0, 0.30, 0.15))
    sa: Vessel = field(default_factory=lambda: Vessel(1.25, 650.0))
    sv: Vessel = field(default_factory=lambda: Vessel(110.0, 2540.0))
    pa: Vessel = field(default_factory=lambda: Vessel(3.5, 140.0))
    pv: Vessel = field(default_factory=lambda: Vessel(15.0, 350.0))
    resistances: Resistances = field(default_factory=Resistances)
    total_volume: float = 5000.0
    initial: InitialState = field(default_factory=InitialState)

    @property
    def cycle_length(self) -> float:
        """T_cycle = 60/HR in s."""
        return 60.0 / self.heart_rate

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, overrides: dict[str, Any] | None = None, path: str = "circulation") -> R1Parameters:
        """Defaults of §3.1 with ``overrides`` (a nested mapping of field names) applied and checked."""
        params = _apply(cls(), overrides or {}, path)
        params.validate(path)
        return params

    def validate(self, path: str = "circulation") -> None:
        """Raise DocumentError(path, …) for a value the model cannot run with."""
        _positive(self.heart_rate, f"{path}.heart_rate")
        _positive(self.total_volume, f"{path}.total_volume")
        for name in ("la", "lv", "ra", "rv"):
            e: Elastance = getattr(self, name)
            p = f"{path}.{name}"
            _positive(e.emin, f"{p}.emin")
            _non_negative(e.eact, f"{p}.eact")
            _non_negative(e.v0, f"{p}.v0")
            _positive(e.contraction, f"{p}.contraction")
            _positive(e.relaxation, f"{p}.relaxation")
            if e.contraction + e.relaxation > self.cycle_length:
                raise DocumentError(
                    f"{p}.relaxation",
                    f"contraction + relaxation = {e.contraction + e.relaxation:g} s exceeds the cycle "
                    f"length {self.cycle_length:g} s (the pulse would overlap the next beat)",
                )
        for name in ("sa", "sv", "pa", "pv"):
            v: Vessel = getattr(self, name)
            _positive(v.compliance, f"{path}.{name}.compliance")
            _non_negative(v.v0, f"{path}.{name}.v0")
        for f in fields(Resistances):
            _positive(getattr(self.resistances, f.name), f"{path}.resistances.{f.name}")
        ini = self.initial
        for f in fields(InitialState):
            if f.name.startswith("v_"):
                _non_negative(getattr(ini, f.name), f"{path}.initial.{f.name}")
        rest = self.total_volume - sum(self.initial_volumes_without_sv())
        if rest <= 0:
            raise DocumentError(
                f"{path}.total_volume",
                f"the initial state leaves {rest:g} mL for the systemic veins (must be positive)",
            )

    def initial_volumes_without_sv(self) -> tuple[float, ...]:
        """Initial volumes (mL) of la, lv, sa, ra, rv, pa, pv from the §3.1 initial state."""
        ini = self.initial
        return (
            ini.v_la,
            ini.v_lv,
            self.sa.v0 + self.sa.compliance * ini.p_sa,
            ini.v_ra,
            ini.v_rv,
            self.pa.v0 + self.pa.compliance * ini.p_pa,
            self.pv.v0 + self.pv.compliance * ini.p_pv,
        )


def _apply(obj: Any, overrides: Any, path: str) -> Any:
    if not isinstance(overrides, dict):
        raise DocumentError(path, f"expected an object, got {type(overrides).__name__}")
    known = {f.name: f for f in fields(obj)}
    changes: dict[str, Any] = {}
    for key, value in overrides.items():
        p = f"{path}.{key}"
        if key not in known:
            raise DocumentError(p, f"unknown field (expected one of {sorted(known)})")
        current = getattr(obj, key)
        if is_dataclass(current):
            changes[key] = _apply(current, value, p)
        else:
            changes[key] = _number(value, p)
    return replace(obj, **changes)


def _number(value: Any, path: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise DocumentError(path, f"expected a number, got {type(value).__name__}")
    if not math.isfinite(value):
        raise DocumentError(path, f"must be finite, got {value!r}")
    return float(value)


def _positive(value: float, path: str) -> None:
    if not value > 0:
        raise DocumentError(path, f"must be positive, got {value!r}")


def _non_negative(value: float, path: str) -> None:
    if not value >= 0:
        raise DocumentError(path, f"must be non-negative, got {value!r}")

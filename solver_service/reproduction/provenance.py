"""The provenance of a reproduction run: software versions, the words of its captions and the
headline infarct effects.
"""

from __future__ import annotations

import platform
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .jafari2019 import Options


def versions() -> dict[str, str]:
    """Versions of this package, Python, numpy, scipy, numba, the platform and the git commit."""
    import numpy
    import scipy

    from .. import __version__

    out = {
        "hermite-heart": __version__,
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "platform": platform.platform(),
    }
    try:
        import numba

        out["numba"] = numba.__version__
    except ImportError:  # pragma: no cover
        pass
    try:
        import subprocess

        out["git"] = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            cwd=Path(__file__).parent,
            timeout=10,
        ).stdout.strip()
    except Exception:  # pragma: no cover - not a checkout
        pass
    return out


def circulation_words(over: dict) -> str:
    """``sa.compliance 0.71, resistances.sys 1.85`` (flattened field paths), or "none"."""

    def flat(d, prefix=""):
        for k, v in sorted(d.items()):
            yield from flat(v, f"{prefix}{k}.") if isinstance(v, dict) else [f"{prefix}{k} {v:g}"]

    return ", ".join(flat(over)) or "none"


def anatomy_words(opts: Options) -> str:
    """``human anatomy, `` for the fitted human template, else nothing (caption words)."""
    return "human anatomy, " if opts.anatomy == "human" else ""


def headline(prov: dict) -> dict[str, float]:
    """Relative infarct effects (%) on total work, LV peak pressure, RV and LV work."""
    h, i = prov["summaries"]["healthy"], prov["summaries"]["infarct"]

    def rel(k):
        return 100.0 * (i[k] - h[k]) / h[k]

    return {
        "total_work_pct": rel("total_work_kpa_ml"),
        "lv_peak_pressure_pct": rel("lv_peak_pressure_mmhg"),
        "rv_work_pct": rel("rv_work_kpa_ml"),
        "lv_work_pct": rel("lv_work_kpa_ml"),
        "healthy_lv_ef_pct": h["lv_ef_pct"],
        "healthy_lv_peak_mmhg": h["lv_peak_pressure_mmhg"],
    }

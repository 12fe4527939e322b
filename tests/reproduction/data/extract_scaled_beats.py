"""Writes ``fe_beats_scaled.npz``: the last FE beat of the size calibration's and the envelope's FE runs.

The runs (2026-12-24, docs/reproduction-metrics.md §2d, §3) are those of::

    reproduce jafari2019 --mesh biventricular --resolution draft --beats 6 --no-unloading-check \
        --circulation '{"resistances": {"sys": 1.85}, "sa": {"compliance": 0.71}}' \
        --calibrate paper --calibrate-rounds 4 --out CAL

and of the envelope's FE corners: the same draft heart at heart scales 1 (``uncalibrated``) to
about 1.16 under the calibrated circulations (``roundK``) and at the corners (``cornerK``). Per
run and case: the last beat's time, LV/RV volume and pressure (float32), the run's R1 overrides,
its heart scale (from its reference mesh's unloaded LV volume against the template's) and Table-3
row (``meta_json``). Run once by hand, naming each run::

    PYTHONPATH=. python tests/reproduction/data/extract_scaled_beats.py uncalibrated=CAL/uncalibrated \
        round1=CAL/round1 ... corner1=ENV/corner1 ...

The stored file (2026-12-24 evening) names: uncalibrated, round1-4 (CAL, §2d), corner1-3 (the first
envelope's corners), strict_start (§2e's start point, a strict steady state) and e2corner1-4 (the
timed envelope's corners, §3).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

CASES = ("healthy", "infarct")


def main(*named: str) -> None:
    from shared.documents import document_files
    from shared.documents.solution_document import SolutionDocument

    runs = dict(a.split("=", 1) for a in named)
    first = json.loads((Path(runs["uncalibrated"]) / "provenance.json").read_text())
    v_template = first["unloading"]["volumes_ml"]["lv_unloaded_ml"]
    arrays, meta = {}, {"runs": {}}
    for run, root in runs.items():
        prov = json.loads((Path(root) / "provenance.json").read_text())
        v = prov["unloading"]["volumes_ml"]["lv_unloaded_ml"]
        meta["runs"][run] = {
            "circulation": prov["options"]["circulation"],
            "heart_scale": float((v / v_template) ** (1.0 / 3.0)),
            "periodicity": {c: prov["periodicity"][c]["max_change_pct"] for c in CASES},
            "rows": {},
        }
        for case in CASES:
            sol = SolutionDocument.from_dict(document_files.load(prov["results"][case]["solution"]))
            b = sol.beat["beats"][-1]
            t = np.asarray(sol.series["t"])
            sel = (t >= b["t_start"] - 1e-9) & (t <= b["t_end"] + 1e-9)
            arrays[f"{run}/{case}/t"] = (t[sel] - b["t_start"]).astype(np.float32)
            for ch in ("lv", "rv"):
                for q in ("v_ml", "p_kpa"):
                    series = np.asarray(sol.series[f"{ch}.{q}"])[sel]
                    arrays[f"{run}/{case}/{ch}_{q}"] = series.astype(np.float32)
            s = prov["summaries"][case]
            meta["runs"][run]["rows"][case] = {k: float(v) for k, v in s.items() if isinstance(v, float)}
    arrays["meta_json"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    out = Path(__file__).with_name("fe_beats_scaled.npz")
    np.savez_compressed(out, **arrays)
    print(out, out.stat().st_size, "bytes")


if __name__ == "__main__":
    main(*sys.argv[1:])

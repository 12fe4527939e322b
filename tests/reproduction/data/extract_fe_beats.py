"""Writes ``fe_beats_draft.npz``: the last FE beat of the four stored FE runs of issue 25's calibration.

The runs are ``reproduce jafari2019 --mesh biventricular --resolution draft --beats 4
--no-unloading-check --calibrate paper --calibrate-rounds 2`` (2026-12-24): the same draft heart
under three circulations (``uncalibrated``, ``round1``, ``round2``); ``round3`` is the FE run at
the circulation the Broyden space mapping proposed from those three
(examples/calibration_next_round.py), run with ``--circulation`` after its prediction was
written. Their solution files are 208 MB; the test of the FE-fitted surrogate needs only, per
run and case, the last beat's time, LV/RV volume and pressure (float32: 7 digits, far below the
surrogate's per-cent errors), the R1 overrides the run used, and the FE Table-3 row
(``meta_json``). Run once by hand::

    PYTHONPATH=. python tests/reproduction/data/extract_fe_beats.py /tmp/reprod/cal_draft /tmp/reprod2_fe
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

RUNS = ("uncalibrated", "round1", "round2", "round3")
CASES = ("healthy", "infarct")


def main(*roots: str) -> None:
    from shared.documents import document_files
    from shared.documents.solution_document import SolutionDocument

    arrays, meta = {}, {"runs": {}}
    for run in RUNS:
        root = next(r for r in roots if (Path(r) / run / "provenance.json").exists())
        prov = json.loads((Path(root) / run / "provenance.json").read_text())
        meta["runs"][run] = {"circulation": prov["options"]["circulation"], "rows": {}}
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
    out = Path(__file__).with_name("fe_beats_draft.npz")
    np.savez_compressed(out, **arrays)
    print(out, out.stat().st_size, "bytes")


if __name__ == "__main__":
    main(*sys.argv[1:])

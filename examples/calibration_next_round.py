"""The space-mapped calibration's next circulation from FE runs already made (issue 25).

``reproduce jafari2019 --calibrate paper`` makes its FE runs itself; this script takes finished
runs instead (folders of ``reproduce jafari2019`` outputs, the first the uncalibrated one: its
FE beats fit the surrogate, kept for all), feeds each to one
:class:`~solver_service.reproduction.space_mapping.SpaceMapping` in order, and prints the
circulation the next FE run should use (``--circulation``) with the calibration's record::

    PYTHONPATH=. python examples/calibration_next_round.py /tmp/reprod/cal_draft/{uncalibrated,round1,round2}
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def main(runs: list[str]) -> dict:
    from shared.documents import document_files
    from shared.documents.solution_document import SolutionDocument
    from solver_service.reproduction.calibrate import (
        PAPER_HEALTHY,
        _table_row,
        calibration_stage,
        coarse_models,
    )
    from solver_service.reproduction.space_mapping import SpaceMapping

    mapping, coarse, stage = SpaceMapping(), None, {}
    for run in runs:
        prov = json.loads((Path(run) / "provenance.json").read_text())
        circ = prov["options"]["circulation"]
        fe = {c: _table_row(prov["summaries"][c]) for c in ("healthy", "infarct")}
        sols = {
            c: SolutionDocument.from_dict(document_files.load(prov["results"][c]["solution"]))
            for c in ("healthy", "infarct")
        }
        coarse = coarse or coarse_models(sols, circ)
        stage, cal = calibration_stage(fe, sols, circ, PAPER_HEALTHY, True, "klotz", coarse, mapping)
        print(
            f"{run}: surrogate vs FE (healthy) "
            + ", ".join(f"{k} {v:+.1f} %" for k, v in stage["surrogate_vs_fe_pct"]["healthy"].items())
            + f"; FE vs paper {', '.join(f'{v:+.1f} %' for v in stage['fe_residuals_pct'].values())}"
            + f"; next {json.dumps(stage['next_circulation'])} ({cal.message}); its 0D row vs the paper "
            + ", ".join(f"{v:+.1f} %" for v in cal.residuals_pct.values())
            + f"; LV EDV {cal.row['lv_edv_ml']:.1f} mL",
            file=sys.stderr,
        )
    print(json.dumps(stage["next_circulation"]))
    return stage


if __name__ == "__main__":
    main(sys.argv[1:])

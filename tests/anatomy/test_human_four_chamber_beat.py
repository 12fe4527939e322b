"""One beat of the human four-chamber template, end to end through the CLI (benchmark).

``hermite-heart template four-chamber --anatomy human``, ``beat-request`` (the add-on's and the
reproduction's builder and defaults: 1 beat, R1 circulation, the AV plane held) and ``solve``. The
stored end-diastolic-sized mesh is the zero-pressure reference, so the heart is dilated (it is
not unloaded). Measured 587 s wall at load 16-17, 114 s CPU, 213 time steps, 1,192 Newton
iterations, 824 MB on the sheet fit stored before (docs/anatomy.md); 81 s inside pytest at load
3.5 on the fit stored after it (the solve 44 s: 214 time steps, 630 Newton iterations); on the
fit stored now (the quality constraint with the face lattice) the solve takes 105 s wall, 95 s
CPU at load 2-3 (213 time steps, 625 Newton iterations, 691 MB; the beat itself 25 s, the
rest mostly the preload inflation, where the secant stalls at load 0.096 and full Newton takes
over: load_stepping).

Checks what must hold for any correct beat, not a paper's numbers: it converges, every
chamber's loop is counter-clockwise (positive work), each chamber fills (EDV above its zero-pressure
cavity) and ejects (ESV below EDV), the LV ejects a physiological fraction and builds more
pressure than the RV, and the ventricles do more work than the atria.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.benchmark

# zero-pressure cavities of the stored mesh (mL, docs/anatomy.md: `info` of the stored fit; the
# fits stored before it had 141.5, 119.0, 46.0, 45.6 and, the sheet, 136.7, 100.9, 45.0, 53.9)
REFERENCE_ML = {"lv": 141.8, "rv": 125.5, "la": 46.8, "ra": 47.8}


def check_beat(summary: dict, reference_ml: dict[str, float] | None = None) -> None:
    """The checks of the module docstring on ``solve --json``'s summary of a one-beat run;
    ``reference_ml``: the mesh's zero-pressure cavities (mL), by default the stored mesh's."""
    reference_ml = REFERENCE_ML if reference_ml is None else reference_ml
    assert summary["converged"], summary.get("failure")
    (beat,) = summary["beats"]
    ch = beat["chambers"]
    assert set(ch) == {"lv", "rv", "la", "ra"}
    for name, c in ch.items():
        assert c["work_kpa_ml"] > 0, name
        assert c["edv"] > reference_ml[name], name
        assert c["esv"] < c["edv"], name
    assert 0.25 < ch["lv"]["ef"] < 0.8  # measured 0.347 (0.349 on the fit stored before)
    assert ch["lv"]["peak_pressure"] > 2 * ch["rv"]["peak_pressure"]  # measured 211 / 30 mmHg
    assert min(ch["lv"]["work_kpa_ml"], ch["rv"]["work_kpa_ml"]) > max(
        ch["la"]["work_kpa_ml"], ch["ra"]["work_kpa_ml"]
    )


def test_one_beat_on_the_human_four_chamber_template(tmp_path):
    def cli(*args: str) -> str:
        p = subprocess.run(
            [sys.executable, "-m", "solver_service", *args], capture_output=True, text=True, timeout=3000
        )
        assert p.returncode == 0, p.stderr[-2000:]
        return p.stdout

    mesh, req = tmp_path / "h4.json", tmp_path / "beat.json"
    cli("template", "four-chamber", "--anatomy", "human", "--out", str(mesh))
    cli("beat-request", str(mesh), "--out", str(req))
    out = cli("solve", str(req), "--out", str(tmp_path / "sol.npz"), "--json", "--quiet")
    check_beat(json.loads(out.strip().splitlines()[-1]))


def test_one_beat_on_the_k5_dome_fit(tmp_path):
    """The k 5 dome fit, ``fit_four_chamber(target, layout=FINE_DOME_LAYOUT)``, beats. Its beat
    used to fail in the preload inflation: the loose load path (the secant without its finish)
    stalled on the free pulmonary rim at every cut down to 1/256, until load_stepping let it give
    way to the full options (docs/anatomy.md, "The dome at k 5"). 10-14 min on 2 cores: the fit
    357 s wall (211 s CPU) and the beat 225 s wall (114 s CPU) at load 5-10 by scripts, 796 s
    inside pytest at load 6-9 (2026-12-25)."""
    pytest.importorskip("scaffoldmaker")
    from shared.documents import document_files
    from shared.documents.mesh_summary import mesh_summary
    from shared.subdivision.derive import derive
    from solver_service.anatomy.four_chamber_fit import FINE_DOME_LAYOUT, fit_four_chamber
    from solver_service.anatomy.scaffold_target import four_chamber_target

    mesh, _ = derive(fit_four_chamber(four_chamber_target(), layout=FINE_DOME_LAYOUT).control)
    path, req = tmp_path / "k5.json", tmp_path / "beat.json"
    document_files.save(mesh.to_dict(), str(path))
    zero = {k: v / 1e3 for k, v in mesh_summary(mesh)["cavities_mm3"].items()}
    cli = [sys.executable, "-m", "solver_service"]
    for args in (
        ["beat-request", str(path), "--out", str(req)],
        ["solve", str(req), "--out", str(tmp_path / "sol.npz"), "--json", "--quiet"],
    ):
        p = subprocess.run([*cli, *args], capture_output=True, text=True, timeout=3000)
        assert p.returncode == 0, p.stderr[-2000:] + p.stdout[-2000:]
    check_beat(json.loads(p.stdout.strip().splitlines()[-1]), zero)

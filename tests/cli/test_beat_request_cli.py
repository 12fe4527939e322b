"""``hermite-heart beat-request``: the one builder's request from the command line, errors by field."""

from __future__ import annotations

from shared.documents import document_files
from shared.documents.beat_request import BeatChoices, build_beat_request
from shared.documents.simulation_request import SimulationRequest
from shared.templates import TEMPLATES
from shared.templates.resolution import resolution_options
from solver_service.cli import main


def test_a_template_heart_gets_the_builders_request(tmp_path, capsys):
    out = tmp_path / "req.json"
    assert main(["beat-request", "--template", "biventricular", "--out", str(out), "--beats", "2"]) == 0
    got = SimulationRequest.from_dict(document_files.load(out))
    mesh = TEMPLATES["biventricular"](**resolution_options("biventricular", "coarse"))
    want = SimulationRequest.from_dict(build_beat_request(mesh, BeatChoices(beats=2)))
    assert got.digest() == want.digest()
    assert got.constraints[0]["face_set"] == "base" and got.beat["beats"] == 2
    assert "face set 'base' fixed" in capsys.readouterr().out


def test_bad_choices_are_one_line_naming_the_field(tmp_path, capsys):
    out = tmp_path / "req.json"
    rc = main(["beat-request", "--template", "lv-ellipsoid", "--dt-ms", "8", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "beat.dt_max_s: must be in [dt_s, 0.02] s, got 0.006" in err and not out.exists()
    rc = main(["beat-request", "--template", "lv-ellipsoid", "--infarct-set", "scar", "--out", str(out)])
    assert rc == 2 and "infarct_set: unknown region 'scar'" in capsys.readouterr().err
    rc = main(["beat-request", "--template", "lv-ellipsoid", "--heart-rate", "200", "--out", str(out)])
    assert rc == 2 and "beat.heart_rate_bpm: must be in [30, 156.25] bpm" in capsys.readouterr().err
    assert main(["beat-request", "--out", str(out)]) == 2
    assert "give a heart-mesh document MESH or --template NAME" in capsys.readouterr().err

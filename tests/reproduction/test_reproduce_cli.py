"""``hermite-heart reproduce``: argument errors are one line with exit code 2, before any solve."""

from __future__ import annotations

import pytest

from solver_service.cli import main


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["nature2020"], "unknown paper 'nature2020'"),
        (["jafari2019", "--beats", "0"], "--beats must be >= 1"),
        (["jafari2019", "--dt", "0.5"], "--dt must lie in"),
        (["jafari2019", "--reference", "x.json", "--unload", "klotz"], "drop --unload"),
        (["jafari2019", "--geometry", "unloaded", "--unload", "klotz"], "already the zero-pressure state"),
        (["jafari2019", "--convergence-beats", "0"], "--convergence-beats must be >= 1"),
        (["jafari2019", "--circulation", "{sys: 1}"], "--circulation is not JSON"),
        (["jafari2019", "--circulation", "[1]"], "--circulation must be a JSON object"),
        (["jafari2019", "--circulation", '{"resistances": {"syss": 1}}'], "--circulation.resistances.syss"),
        # the idealised four-chamber mesh has no "draft" resolution and its refined one no
        # refinement: refused before any solve (--convergence would otherwise fail only after the
        # chosen mesh's cases ran)
        (
            ["jafari2019", "--anatomy", "idealised", "--resolution", "refined", "--convergence"],
            "no refine",
        ),
        (["jafari2019", "--anatomy", "idealised", "--resolution", "draft"], "resolution"),
        # the four-chamber mesh's default anatomy is the human template, which has one resolution:
        # the refusal says so and names the way to the idealised template's resolutions
        (["jafari2019", "--resolution", "refined"], "default anatomy, human,"),
        (["jafari2019", "--mesh", "four-chamber", "--convergence"], "--anatomy idealised"),
        # an infarct given by name must exist and lie in the LV wall: refused before any solve
        (["jafari2019", "--mesh", "biventricular", "--infarct-set", "nope"], "unknown element set 'nope'"),
        (["jafari2019", "--mesh", "biventricular", "--infarct-set", "RV"], "is not in the LV wall"),
        (
            ["jafari2019", "--calibrate", "paper", "--calibrate-rounds", "0"],
            "--calibrate-rounds must be >= 1",
        ),
        (["jafari2019", "--calibrate", "paper", "--envelope"], "--calibrate or --envelope"),
        (["jafari2019", "--envelope", "--envelope-workers", "0"], "--envelope-workers must be >= 1"),
        (["jafari2019", "--envelope", "--envelope-from", "no/such/run"], "holds no reproduction outputs"),
        # the strict steady state and the calibration's start point (docs/reproduction-metrics.md §2e)
        (["jafari2019", "--steady-state-pct", "0"], "--steady-state-pct must be > 0"),
        (["jafari2019", "--steady-state-ml", "-1"], "--steady-state-ml must be > 0"),
        (["jafari2019", "--calibrate", "paper", "--calibrate-start", "{x"], "neither a folder nor JSON"),
        (["jafari2019", "--calibrate", "paper", "--calibrate-start", '{"heart_scale": 1}'], '{"circulation"'),
        (
            ["jafari2019", "--calibrate-start", '{"circulation": {}, "heart_scale": 9}'],
            "heart_scale must be a number in [0.2, 5]",
        ),
        (
            ["jafari2019", "--calibrate", "paper", "--calibrate-start", '{"circulation": {"sa": {"c": 1}}}'],
            "--calibrate-start.circulation.sa.c",
        ),
    ],
)
def test_reproduce_argument_errors(tmp_path, capsys, args, message):
    rc = main(["reproduce", *args, "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2
    assert message in err
    assert len(err.strip().splitlines()) == 1


def test_circulation_overrides_from_a_file(tmp_path, capsys):
    # @FILE reads the overrides from a file: its errors name the file, and a bad field its path
    bad_json = tmp_path / "bad.json"
    bad_json.write_text("{resistances: 1}")
    bad_field = tmp_path / "field.json"
    bad_field.write_text('{"sv": {"complianse": 50}}')
    for arg, message in (
        (f"@{tmp_path / 'missing.json'}", "cannot read"),
        (f"@{bad_json}", f"--circulation ({bad_json}) is not JSON"),
        (f"@{bad_field}", "--circulation.sv.complianse"),
    ):
        rc = main(["reproduce", "jafari2019", "--circulation", arg, "--out", str(tmp_path / "o")])
        err = capsys.readouterr().err
        assert rc == 2 and message in err and len(err.strip().splitlines()) == 1, err
    # a valid file passes the circulation check: the run gets as far as the infarct set (refused)
    good = tmp_path / "good.json"
    good.write_text('{"resistances": {"sys": 1.2}, "sv": {"compliance": 50}}')
    args = ["reproduce", "jafari2019", "--mesh", "biventricular", "--circulation", f"@{good}"]
    rc = main([*args, "--infarct-set", "nope", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "unknown element set 'nope'" in err

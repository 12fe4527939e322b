"""``hermite-heart unload``: argument errors are one line with exit code 2 (no solve needed)."""

from __future__ import annotations

import pytest

from shared.documents import document_files
from shared.templates.lv_ellipsoid import lv_ellipsoid
from solver_service.cli import main


@pytest.fixture(scope="module")
def lv_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("unload") / "lv.json"
    document_files.save(lv_ellipsoid(4, 2, 1, size="human").to_dict(), path)
    return path


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ([], "--edp is required"),
        (["--edp", "lv"], "chamber=value pairs"),
        (["--edp", "lv=abc"], "not a number"),
        (["--edp", "rv=5"], "no cavity 'rv'"),
        (["--edp", "lv=8", "--edv", "rv=100"], "same chambers"),
        (["--edp", "lv=8", "--edv", "lv=100", "--method", "fixed-point"], "--edv is for --method klotz"),
    ],
)
def test_unload_argument_errors(lv_file, tmp_path, capsys, args, message):
    rc = main(["unload", str(lv_file), "--out", str(tmp_path / "u.json"), *args])
    err = capsys.readouterr().err
    assert rc == 2
    assert message in err
    assert len(err.strip().splitlines()) == 1

"""Settings: loopback by default; any other bind address needs a token."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from solver_service.commands.serve import register
from solver_service.settings import Settings, is_loopback


def test_defaults_bind_loopback():
    s = Settings()
    assert s.host == "127.0.0.1" and is_loopback(s.host) and s.token is None


@pytest.mark.parametrize("host", ["0.0.0.0", "192.168.1.5", "::", "example.org"])
def test_non_loopback_needs_a_token(host):
    with pytest.raises(ValidationError, match="requires an API token"):
        Settings(host=host)
    assert Settings(host=host, token="x" * 16).token_value == "x" * 16


def test_short_tokens_are_refused():
    with pytest.raises(ValidationError, match="at least 16"):
        Settings(token="short")


def test_environment_is_read(monkeypatch, tmp_path):
    monkeypatch.setenv("HERMITE_HEART_WORKERS", "3")
    monkeypatch.setenv("HERMITE_HEART_DATA_DIR", str(tmp_path))
    s = Settings()
    assert s.workers == 3 and s.data_dir == tmp_path


def test_serve_refuses_an_open_bind_without_token(capsys):
    from solver_service.cli import main

    assert main(["serve", "--host", "0.0.0.0", "--port", "1"]) == 2
    assert "requires an API token" in capsys.readouterr().err
    assert callable(register)


@pytest.mark.parametrize("token", [" " * 20, "\t" * 16 + "abc", "abc" + " " * 16, "short-token-123 "])
def test_blank_or_padded_short_tokens_are_refused(token):
    # 20 spaces used to pass the length check (issue 14): what counts is the non-space characters.
    with pytest.raises(ValidationError, match="at least 16 characters"):
        Settings(token=token)


def test_tokens_with_inner_spaces_or_controls_are_refused():
    for token in ("abcdefgh ijklmnopq", "abcdefghijklmnopq\x00", "abcdefghijklmnopq\n"):
        with pytest.raises(ValidationError, match="spaces or control"):
            Settings(token=token)


def test_limits_setting_overrides_the_defaults(monkeypatch):
    monkeypatch.setenv("HERMITE_HEART_LIMITS", '{"max_elements": 7, "max_cost": 123}')
    s = Settings()
    assert s.limits_value.max_elements == 7 and s.limits_value.max_cost == 123
    assert s.limits_value.max_nodes == Settings(limits={}).limits_value.max_nodes
    with pytest.raises(ValidationError, match="unknown limit"):
        Settings(limits={"max_elephants": 3})

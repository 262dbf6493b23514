"""The service's settings: defaults, SHIELDCARE_* variables, the TOML file, clear errors."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError

from backend.cli import main
from backend.settings import Settings


def test_defaults(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    for name in ("SHIELDCARE_CONFIG", "SHIELDCARE_BOARD", "SHIELDCARE_DATA_DIR",
                 "SHIELDCARE_DATABASE_URL", "SHIELDCARE_PORT", "SHIELDCARE_HOST"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path))
    s = Settings()
    assert (s.board, s.host, s.port) == ("sim", "127.0.0.1", 8000)
    assert s.data_dir == tmp_path / "shieldcare"
    assert s.db_url == f"sqlite:///{tmp_path / 'shieldcare' / 'shieldcare.db'}"
    assert s.cors_origins == []


def test_environment_and_file_and_flags(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    cfg = tmp_path / "shieldcare.toml"
    cfg.write_text('port = 9001\nboard = "serial"\nserial_port = "/dev/ttyACM3"\n')
    monkeypatch.setenv("SHIELDCARE_CONFIG", str(cfg))
    monkeypatch.setenv("SHIELDCARE_DATABASE_URL", "sqlite:////tmp/x.db")
    monkeypatch.setenv("SHIELDCARE_PORT", "9002")
    s = Settings()
    assert s.port == 9002  # the environment beats the file
    assert s.board == "serial" and s.serial_port == "/dev/ttyACM3"
    assert s.db_url == "sqlite:////tmp/x.db"
    assert Settings(port=9003).port == 9003  # flags beat both


@pytest.mark.parametrize("env", [
    {"SHIELDCARE_BOARD": "usb"}, {"SHIELDCARE_PORT": "0"}, {"SHIELDCARE_PORT": "eighty"},
    {"SHIELDCARE_COMMAND_TIMEOUT_S": "nan"}, {"SHIELDCARE_SERIAL_PORT": " "},
])
def test_bad_settings_are_refused(monkeypatch: pytest.MonkeyPatch, env: dict[str, str]) -> None:
    monkeypatch.delenv("SHIELDCARE_CONFIG", raising=False)
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    with pytest.raises(ValidationError):
        Settings()


def test_a_missing_or_broken_config_file_is_an_error(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setenv("SHIELDCARE_CONFIG", str(tmp_path / "nope.toml"))
    with pytest.raises(ValueError, match="no such file"):
        Settings()
    bad = tmp_path / "bad.toml"
    bad.write_text("port = = 1")
    monkeypatch.setenv("SHIELDCARE_CONFIG", str(bad))
    with pytest.raises(ValueError, match="not valid TOML"):
        Settings()


def test_serve_refuses_bad_settings_in_one_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.delenv("SHIELDCARE_CONFIG", raising=False)
    monkeypatch.setenv("SHIELDCARE_COMMAND_TIMEOUT_S", "-1")
    assert main(["serve"]) == 2
    err = capsys.readouterr().err
    assert "bad settings" in err and "command_timeout_s" in err and "Traceback" not in err

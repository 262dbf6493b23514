"""``shieldcare user add``: password from stdin or a prompt, exit codes, one-line errors."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import pytest
from sqlalchemy import select

from backend.auth import passwords
from backend.cli import main
from backend.storage.audit import AuditLog
from backend.storage.db import Database
from backend.storage.models import User

from .conftest import PASSWORD


@pytest.fixture(autouse=True)
def _clean_env(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in list(os.environ):
        if name.startswith("SHIELDCARE_"):
            monkeypatch.delenv(name)


def _run(argv: list[str], stdin: str, monkeypatch: pytest.MonkeyPatch) -> int:
    monkeypatch.setattr(sys, "stdin", io.StringIO(stdin))
    return main(argv)


def _users(url: str) -> dict[str, User]:
    db = Database(url)
    try:
        with db.session() as s:
            return {u.name: u for u in s.scalars(select(User))}
    finally:
        db.dispose()


def test_add_from_stdin(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    code = _run(["user", "add", "ada", "--role", "admin", "--data-dir", str(tmp_path)],
                f"{PASSWORD}\nignored second line\n", monkeypatch)
    out, err = capsys.readouterr()
    assert code == 0, err
    assert out.strip() == "created user ada with role admin"
    url = f"sqlite:///{tmp_path / 'shieldcare.db'}"
    ada = _users(url)["ada"]
    assert ada.role == "admin" and passwords.verify_password(ada.password_hash, PASSWORD)
    db = Database(url)
    try:
        event = AuditLog(db).recent()[0]
        assert event["action"] == "user.create" and event["actor_kind"] == "system"
    finally:
        db.dispose()


def test_database_url_flag_and_env(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    url = f"sqlite:///{tmp_path / 'elsewhere' / 'x.db'}"
    assert _run(["user", "add", "vic", "--role", "viewer", "--database-url", url],
                PASSWORD + "\r\n", monkeypatch) == 0
    assert passwords.verify_password(_users(url)["vic"].password_hash, PASSWORD)
    url2 = f"sqlite:///{tmp_path / 'env.db'}"
    monkeypatch.setenv("SHIELDCARE_DATABASE_URL", url2)
    assert _run(["user", "add", "sue", "--role", "supervisor"], PASSWORD, monkeypatch) == 0
    assert set(_users(url2)) == {"sue"}


@pytest.mark.parametrize(
    ("argv", "stdin", "message"),
    [
        (["user", "add", "bob", "--role", "nurse"], PASSWORD, "invalid choice: 'nurse'"),
        (["user", "add", "bob"], PASSWORD, "--role"),
        (["user", "add", "bob", "--role", "viewer"], "short\n", "at least 10 characters"),
        (["user", "add", "bob", "--role", "viewer"], "bbbbbbbbbbbb\n", "one character"),
        (["user", "add", "bobby.smith", "--role", "viewer"], "Bobby.Smith\n", "the user name"),
        (["user", "add", "bob", "--role", "viewer"], "", "no password"),
        (["user", "add", "bad name", "--role", "viewer"], PASSWORD, "user name must be"),
    ],
)
def test_bad_input_exits_2(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys, argv: list[str], stdin: str,
    message: str
) -> None:
    code = _run([*argv, "--data-dir", str(tmp_path)], stdin, monkeypatch)
    err = capsys.readouterr().err
    assert code == 2
    assert message in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_duplicate_name_exits_2(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    argv = ["user", "add", "ada", "--role", "admin", "--data-dir", str(tmp_path)]
    assert _run(argv, PASSWORD, monkeypatch) == 0
    capsys.readouterr()
    assert _run([*argv[:2], "ADA", *argv[3:]], PASSWORD, monkeypatch) == 2
    err = capsys.readouterr().err
    assert "already exists" in err and len(err.strip().splitlines()) == 1


def test_prompt_asks_twice(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    answers = iter([PASSWORD, PASSWORD, PASSWORD, "something else!"])
    prompts: list[str] = []

    def fake_getpass(prompt: str = "") -> str:
        prompts.append(prompt)
        return next(answers)

    monkeypatch.setattr("getpass.getpass", fake_getpass)
    monkeypatch.setattr(sys, "stdin", Tty())
    argv = ["user", "add", "ada", "--role", "admin", "--data-dir", str(tmp_path)]
    assert main(argv) == 0
    assert prompts == ["Password: ", "Password again: "]
    assert main([*argv[:2], "bob", *argv[3:]]) == 2
    assert "the two passwords differ" in capsys.readouterr().err


def test_console_script_end_to_end(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("SHIELDCARE_")}
    env["SHIELDCARE_DATA_DIR"] = str(tmp_path)
    done = subprocess.run(
        [sys.executable, "-m", "backend.cli", "user", "add", "cara", "--role", "caregiver"],
        input=PASSWORD + "\n", env=env, cwd=tmp_path, capture_output=True, text=True, timeout=60,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "created user cara with role caregiver"
    user = _users(f"sqlite:///{tmp_path / 'shieldcare.db'}")["cara"]
    assert "m=65536" in user.password_hash  # the real cost outside the tests

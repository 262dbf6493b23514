"""``shieldcare user add NAME --role ROLE``: create a user from the shell (issue 4).

The password comes from an interactive prompt (asked twice), or, when stdin is not a terminal,
from its first line. The database is the service's (``SHIELDCARE_*`` settings, or the flags); its
schema is upgraded first. Exit 0 with one confirming line; 2 with one error line for bad input.
"""

from __future__ import annotations

import argparse
import getpass
import os
import sys
from pathlib import Path
from typing import Any

from backend.auth.roles import ROLE_NAMES


def add_subcommand(sub: Any) -> None:
    """Register ``user add`` on the top-level subparsers ``sub``."""
    user = sub.add_parser(
        "user",
        help="manage users from the shell (user add)",
        description="Manage the service's users from the shell.",
    )
    actions = user.add_subparsers(dest="user_command", metavar="ACTION", required=True)
    add = actions.add_parser(
        "add",
        help="create a user (password from a prompt, or the first line of stdin)",
        description="Create a user. The password is asked twice on a terminal; otherwise it is "
        "the first line of stdin (echo \"$PW\" | shieldcare user add alice --role admin).",
    )
    add.add_argument("name", metavar="NAME", help="the user name (letters, digits, . _ - @)")
    add.add_argument("--role", required=True, choices=ROLE_NAMES, help="the user's role")
    add.add_argument("--data-dir", metavar="DIR", help="the data directory (SHIELDCARE_DATA_DIR)")
    add.add_argument(
        "--database-url", metavar="URL", help="any SQLAlchemy URL (SHIELDCARE_DATABASE_URL)"
    )
    add.set_defaults(handler=cmd_user_add)


def _fail(prog: str, message: str) -> int:
    print(f"{prog}: error: {message}", file=sys.stderr)
    return 2


def read_password(prog: str) -> str:
    """The new password: prompted twice on a terminal, else stdin's first line."""
    if sys.stdin is not None and sys.stdin.isatty():
        first = getpass.getpass("Password: ")
        if getpass.getpass("Password again: ") != first:
            raise ValueError("the two passwords differ")
        return first
    line = sys.stdin.readline() if sys.stdin is not None else ""
    password = line.rstrip("\r\n")
    if not password:
        raise ValueError("no password: give it on the first line of stdin")
    return password


def cmd_user_add(args: argparse.Namespace, prog: str) -> int:
    from pydantic import ValidationError
    from sqlalchemy.exc import SQLAlchemyError

    from backend.auth import passwords, users
    from backend.auth.roles import Role
    from backend.settings import Settings
    from backend.storage.audit import AuditLog
    from backend.storage.db import Database

    prog = f"{prog} {args.user_command}"
    overrides: dict[str, Any] = {}
    if args.data_dir:
        overrides["data_dir"] = Path(args.data_dir).expanduser()
    if args.database_url:
        overrides["database_url"] = args.database_url
    try:
        settings = Settings(**overrides)
    except (ValidationError, ValueError) as exc:
        first = str(exc).splitlines()
        return _fail(prog, f"bad settings: {' '.join(first[:3])}")
    role = Role.parse(args.role)
    try:
        users.check_name(args.name)
        password = read_password(prog)
        passwords.check_policy(password, args.name)
    except (users.UserError, passwords.WeakPassword, ValueError) as exc:
        return _fail(prog, str(exc))
    except (EOFError, OSError) as exc:
        return _fail(prog, f"could not read the password ({exc})")
    try:
        db = Database(settings.db_url)
    except (SQLAlchemyError, OSError, ValueError) as exc:
        return _fail(prog, f"cannot open the database: {exc}")
    try:
        db.upgrade()
        with db.session() as s:
            user = users.create_user(s, args.name, password, role)
            user_id = user.id
        who = os.environ.get("USER") or os.environ.get("LOGNAME") or "shell"
        AuditLog(db).record(
            f"cli:{who}",
            "user.create",
            {"user_id": user_id, "name": args.name, "role": role.api_name, "via": "cli"},
            kind="system",
        )
    except users.UserError as exc:
        return _fail(prog, str(exc))
    except SQLAlchemyError as exc:
        return _fail(prog, f"database error: {str(exc).splitlines()[0]}")
    finally:
        db.dispose()
    print(f"created user {args.name} with role {role.api_name}")
    return 0

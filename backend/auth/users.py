"""User accounts: names, creation, lookup; shared by the API and ``shieldcare user add``."""

from __future__ import annotations

import re
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.auth import passwords
from backend.auth.roles import Role
from backend.storage.models import NAME_MAX, User

#: a user or API key name: letters, digits and . _ - @, starting with a letter or digit
NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._@-]*$"
_NAME_RE = re.compile(NAME_PATTERN)


class UserError(ValueError):
    """A user could not be created or changed; the message says why."""


class DuplicateName(UserError):
    """Another user has this name (names are compared ignoring case)."""


def check_name(name: str, what: str = "user name") -> None:
    """Raise :class:`UserError` unless ``name`` is a valid name."""
    if not 1 <= len(name) <= NAME_MAX or not _NAME_RE.match(name):
        raise UserError(
            f"the {what} must be 1-{NAME_MAX} letters, digits or . _ - @, "
            "starting with a letter or digit"
        )


def find_by_name(s: Session, name: str) -> User | None:
    """The user called ``name`` (ignoring case), or None."""
    return s.scalars(select(User).where(User.name_key == name.lower())).first()


def count_users(s: Session) -> int:
    return s.scalar(select(func.count()).select_from(User)) or 0


def count_enabled_admins(s: Session) -> int:
    query = select(func.count()).select_from(User).where(
        User.role == Role.ADMIN.api_name, User.disabled.is_(False)
    )
    return s.scalar(query) or 0


def create_user(s: Session, name: str, password: str, role: Role) -> User:
    """A new enabled user; UserError / WeakPassword / DuplicateName for bad input."""
    check_name(name)
    passwords.check_policy(password, name)
    existing = find_by_name(s, name)
    if existing is not None:
        same = "" if existing.name == name else f" as {existing.name!r} (names ignore case)"
        raise DuplicateName(f"a user named {name!r} already exists{same}")
    user = User(
        name=name,
        role=role.api_name,
        password_hash=passwords.hash_password(password),
        disabled=False,
    )
    s.add(user)
    s.flush()
    return user


def public(user: User) -> dict[str, Any]:
    """A user as the API shows it (never the hash)."""
    return {
        "id": user.id,
        "name": user.name,
        "role": user.role,
        "disabled": user.disabled,
        "created_at": user.created_at.isoformat(),
    }

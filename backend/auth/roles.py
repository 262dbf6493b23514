"""The four roles, ordered: each may do what the ones below it may (issue 4, docs/AUTH.md)."""

from __future__ import annotations

from enum import IntEnum


class Role(IntEnum):
    """viewer (read) < caregiver (operate) < supervisor (settings, faults) < admin (users)."""

    VIEWER = 1
    CAREGIVER = 2
    SUPERVISOR = 3
    ADMIN = 4

    @property
    def api_name(self) -> str:
        """The name in the API and the database: ``"caregiver"``."""
        return self.name.lower()

    @classmethod
    def parse(cls, text: str) -> Role:
        """``"caregiver"`` → ``Role.CAREGIVER``; ValueError naming the choices otherwise."""
        try:
            return cls[text.strip().upper()]
        except KeyError:
            choices = ", ".join(r.api_name for r in cls)
            raise ValueError(f"unknown role {text!r}; choose one of {choices}") from None


ROLE_NAMES = tuple(r.api_name for r in Role)
#: what an API key's scope acts as
SCOPE_ROLES = {"operate": Role.CAREGIVER, "read": Role.VIEWER}

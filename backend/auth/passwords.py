"""Password hashing with argon2id (memory-hard, argon2-cffi) and the password policy."""

from __future__ import annotations

import threading

from argon2 import PasswordHasher, Type
from argon2.exceptions import InvalidHashError, VerificationError

MIN_LENGTH = 10
MAX_LENGTH = 256

_lock = threading.Lock()
_hasher = PasswordHasher(type=Type.ID)  # argon2-cffi's defaults: t=3, m=64 MiB, p=4
_dummy_hash: str | None = None


class WeakPassword(ValueError):
    """The password breaks the policy; the message says which rule, in plain words."""


def set_parameters(*, time_cost: int, memory_cost_kib: int, parallelism: int = 1) -> None:
    """Change the argon2id cost (tests use a cheap one; hashes made before need a rehash)."""
    global _hasher, _dummy_hash
    with _lock:
        _hasher = PasswordHasher(
            time_cost=time_cost,
            memory_cost=memory_cost_kib,
            parallelism=parallelism,
            type=Type.ID,
        )
        _dummy_hash = None


def reset_parameters() -> None:
    """Back to argon2-cffi's default cost."""
    global _hasher, _dummy_hash
    with _lock:
        _hasher = PasswordHasher(type=Type.ID)
        _dummy_hash = None


def hash_password(password: str) -> str:
    """An encoded argon2id hash of ``password`` (salted)."""
    return _hasher.hash(password)


def verify_password(password_hash: str, password: str) -> bool:
    """Whether ``password`` matches ``password_hash``; False for a malformed hash too."""
    try:
        return _hasher.verify(password_hash, password)
    except (VerificationError, InvalidHashError):
        return False


def needs_rehash(password_hash: str) -> bool:
    """Whether the hash was made with other parameters than the current ones."""
    try:
        return _hasher.check_needs_rehash(password_hash)
    except (InvalidHashError, ValueError):
        return True


def burn_verify(password: str) -> None:
    """The same argon2 work as a real check, for a name that does not exist (no timing leak)."""
    global _dummy_hash
    with _lock:
        if _dummy_hash is None:
            _dummy_hash = _hasher.hash("not a real password, only for timing")
        dummy = _dummy_hash
    verify_password(dummy, password)


def check_policy(password: str, name: str) -> None:
    """Raise :class:`WeakPassword` unless ``password`` is acceptable for user ``name``."""
    if len(password) < MIN_LENGTH:
        raise WeakPassword(f"the password must have at least {MIN_LENGTH} characters")
    if len(password) > MAX_LENGTH:
        raise WeakPassword(f"the password must have at most {MAX_LENGTH} characters")
    if len(set(password)) == 1:
        raise WeakPassword("the password must not be one character repeated")
    if password.strip().lower() == name.strip().lower():
        raise WeakPassword("the password must not be the user name")

"""argon2id hashing and the password policy."""

from __future__ import annotations

import pytest

from backend.auth import passwords


def test_hash_and_verify() -> None:
    h = passwords.hash_password("correct horse battery")
    assert h.startswith("$argon2id$")
    assert passwords.verify_password(h, "correct horse battery")
    assert not passwords.verify_password(h, "correct horse batterY")
    assert not passwords.verify_password("not a hash", "x")
    assert passwords.hash_password("same password") != passwords.hash_password("same password")


def test_default_cost_is_memory_hard() -> None:
    passwords.reset_parameters()
    h = passwords.hash_password("correct horse battery")
    assert "m=65536" in h  # 64 MiB
    assert not passwords.needs_rehash(h)


def test_needs_rehash_after_a_cost_change() -> None:
    h = passwords.hash_password("correct horse battery")
    assert not passwords.needs_rehash(h)
    passwords.set_parameters(time_cost=2, memory_cost_kib=16)
    assert passwords.needs_rehash(h)
    assert passwords.verify_password(h, "correct horse battery")  # old hashes still verify
    assert passwords.needs_rehash("garbage")


def test_burn_verify_runs() -> None:
    passwords.burn_verify("anything at all")


@pytest.mark.parametrize(
    ("password", "message"),
    [
        ("short", "at least 10 characters"),
        ("aaaaaaaaaaaa", "one character repeated"),
        ("Margaret.Smith", "not be the user name"),
        ("x" * 257, "at most 256"),
    ],
)
def test_policy_refuses(password: str, message: str) -> None:
    with pytest.raises(passwords.WeakPassword, match=message):
        passwords.check_policy(password, "margaret.smith")


def test_policy_accepts() -> None:
    passwords.check_policy("correct horse battery", "alice")
    passwords.check_policy("0123456789", "alice")

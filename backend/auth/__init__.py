"""Authentication: roles, password hashing, login rate limit, login sessions and API keys."""

"""Storage: the SQLAlchemy models, the database handle and the audit trail (DESIGN.md §7)."""

"""Alembic migrations of the pedictl trial database (ships as pedictl._schema)."""

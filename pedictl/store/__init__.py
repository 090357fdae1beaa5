"""The trial database: the SQLAlchemy writer (:mod:`.writer`), the read queries that need no
SQLAlchemy (:mod:`.reader`) and the trajectory encoding (:mod:`.codec`).

Kept empty: a read command imports :mod:`.reader` without SQLAlchemy.
"""

"""Files written so that no reader ever sees half of one: generated files (URDFs) once per
content into the temp directory, and outputs replaced atomically (:func:`write_atomic`)."""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path


def write_once(text: str, stem: str, suffix: str) -> Path:
    """Write ``text`` to ``<tmp>/<stem>-<hash><suffix>`` unless it is there, and return the path.

    The name carries a hash of the content, so a changed model never reuses a stale file; the
    write is atomic (os.replace), so concurrent runs never see half a file.
    """
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    path = Path(tempfile.gettempdir()) / f"{stem}-{digest}{suffix}"
    if not path.exists():
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=suffix + ".tmp")
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    return path


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file beside it, renamed into place (a
    reader sees the old file or the new one, never half), with the usual umask permissions."""
    fd, tmp = tempfile.mkstemp(dir=path.resolve().parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise

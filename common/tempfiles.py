"""Generated files (URDFs) written once per content into the temp directory."""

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

"""Writing files so that a failure leaves no half-written file behind."""

from __future__ import annotations

from pathlib import Path


def write_atomic(path: Path, data: bytes | str) -> None:
    """Write data (bytes, or text) to path through a hidden temporary file beside it that
    replaces path only once complete; a failed write removes the temporary file and leaves
    any earlier path as it was."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        if isinstance(data, bytes):
            tmp.write_bytes(data)
        else:
            tmp.write_text(data)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)

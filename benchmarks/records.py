"""Appending a record to a benchmark's JSON list: read and replace the file under a lock, so
two processes can append to the same file."""

from __future__ import annotations

import fcntl
import json
import os
from pathlib import Path


def append_record(out: Path, rec: dict) -> None:
    """Append `rec` to the JSON list in `out` (created if missing), atomically, under a lock."""
    with open(out.with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        recs = json.loads(out.read_text()) if out.exists() else []
        recs.append(rec)
        tmp = out.with_suffix(".tmp")
        tmp.write_text(json.dumps(recs, indent=1, allow_nan=False) + "\n")
        os.replace(tmp, out)

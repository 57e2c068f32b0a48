"""Writing a model directory whole: every file or none, the previous model intact on a crash.

Snapshot classifiers (:mod:`classifiers.storage`), sequence models (:mod:`classifiers.sequence`)
and the mask network (:mod:`classifiers.segmentation`) each save a directory of a few files;
this is how all of them replace one.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path

from petri.durable import atomic_write_bytes, fsync_dir


def replace_directory(target: str | os.PathLike[str], files: Mapping[str, bytes]) -> Path:
    """Write ``files`` (plain names -> content) as the directory ``target``, atomically.

    The new directory is built beside the target (each file synced) and renamed into place, so
    a reader never sees a half-written model and a crash leaves the previous one intact; the
    parent directory is synced last. The caller checks that ``target`` may be replaced.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
    try:
        for name, content in files.items():
            atomic_write_bytes(staging / name, content)
        if target.exists():
            # rename the old model onto a fresh empty directory (allowed for directories)
            old = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=target.parent))
            os.replace(target, old)
            os.replace(staging, target)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(staging, target)
        fsync_dir(target.parent)
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)
    return target

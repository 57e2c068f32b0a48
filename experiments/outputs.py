"""What the experiments' command lines write: the figures as JSON and the markdown section."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any


def write_outputs(figures: Any, section: str, out: Path | None, markdown: Path | None,
                  error: type[Exception]) -> str:
    """Write ``figures`` (JSON) to ``out`` and ``section`` to ``markdown``, each if given; the
    JSON text. A file that cannot be written raises ``error`` naming it, in one line."""
    text = json.dumps(figures, indent=2)
    for path, content in ((out, text + "\n"), (markdown, section)):
        if path is not None:
            try:
                path.write_text(content)
            except OSError as exc:
                raise error(f"{path}: cannot write: {exc.strerror}") from None
    return text

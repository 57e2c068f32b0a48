"""PNG plots of an evaluation: confusion matrix and training curve (matplotlib, Agg canvas).

Uses ``matplotlib.figure.Figure`` with the Agg canvas directly, never pyplot, so nothing
global (backend, open figures) changes in the calling process.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from typing import Any


def _png(fig: Any) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    return buffer.getvalue()


def _figure(width: float, height: float) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def plot_confusion(matrix: Sequence[Sequence[int]], labels: Sequence[Any], title: str = "") -> bytes:
    """The confusion matrix (rows: true, columns: predicted) as PNG bytes."""
    n = len(labels)
    fig = _figure(1.6 + 0.55 * n, 1.2 + 0.5 * n)
    ax = fig.add_subplot()
    image = ax.imshow(matrix, cmap="Blues")
    fig.colorbar(image, ax=ax)
    ax.set_xticks(range(n), [str(v) for v in labels], rotation=45, ha="right")
    ax.set_yticks(range(n), [str(v) for v in labels])
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    top = max((max(row) for row in matrix), default=0)
    for i, row in enumerate(matrix):
        for j, v in enumerate(row):
            ax.text(j, i, str(v), ha="center", va="center", color="white" if v > top / 2 else "black", fontsize=8)
    ax.set_title(title or "confusion matrix")
    fig.tight_layout()
    return _png(fig)


def plot_training_curve(history: Mapping[str, Sequence[float]], title: str = "") -> bytes:
    """Accuracy and loss per epoch, training vs held-out, as PNG bytes (cf. seed 002 Fig. 8-9)."""
    fig = _figure(9, 3.6)
    for k, metric in enumerate(("accuracy", "loss")):
        ax = fig.add_subplot(1, 2, k + 1)
        for prefix, name in (("train", "training"), ("val", "test")):
            values = history.get(f"{prefix}_{metric}")
            if values:
                ax.plot(range(1, len(values) + 1), values, label=name)
        ax.set_xlabel("epoch")
        ax.set_ylabel(metric)
        ax.grid(alpha=0.3)
        ax.legend()
    fig.suptitle(title or "training curve")
    fig.tight_layout()
    return _png(fig)

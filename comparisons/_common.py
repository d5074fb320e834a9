"""Helpers shared by the comparison scripts: CSV writing, figure saving, 2-D outlines,
summary statistics.

The scripts import it by putting ``comparisons/`` on ``sys.path`` (they also run as
``vfix compare <name>``, which loads them by path).
"""

from __future__ import annotations

import csv
from collections.abc import Iterable
from pathlib import Path

import numpy as np


def write_csv(path: Path, rows: list[dict], fields: tuple[str, ...]) -> None:
    """Write ``rows`` with the columns ``fields`` (None as an empty cell)."""
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields, lineterminator="\n")
        writer.writeheader()
        writer.writerows([{k: ("" if r[k] is None else r[k]) for k in fields} for r in rows])


def save_figure(fig, path: Path, dpi: int = 110) -> Path:
    """Lay out, write (nothing clipped at the edges) and close a pyplot figure."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return path


def outline(points: np.ndarray) -> np.ndarray:
    """Closed 2-D convex outline (K+1, 2) of ``points`` (N, 2)."""
    from scipy.spatial import ConvexHull as Hull2D

    v = points[Hull2D(points).vertices]
    return np.vstack([v, v[:1]])


def stats(values: Iterable) -> tuple[float | None, float | None, float | None]:
    """(mean, min, max) of the values that are not None; (None, None, None) if none are."""
    v = [x for x in values if x is not None]
    if not v:
        return None, None, None
    return float(np.mean(v)), float(np.min(v)), float(np.max(v))


def rounded(x: float | None, nd: int = 4) -> float | None:
    """``round(x, nd)``, None stays None."""
    return None if x is None else round(x, nd)

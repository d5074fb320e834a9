"""Where the shipped data lives: inside the installed package (a wheel carries
``robots/`` and ``scenarios/`` as ``vfix/_data/``, see ``setup.py``), or in the source
checkout next to ``src/``.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def shipped(folder: str) -> Path:
    """The folder ``robots`` or ``scenarios`` of this installation."""
    packaged = _PACKAGE / "_data" / folder
    return packaged if packaged.is_dir() else _PACKAGE.parents[1] / folder

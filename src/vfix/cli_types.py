"""argparse ``type`` functions for the paths the ``vfix`` commands write.

They check an output path when the command line is read, so one that cannot be written
(a file where a folder is wanted, a folder under a file, an image format matplotlib
cannot save) stops the command with argparse's ``vfix <cmd>: error: ...`` and exit
code 2 before anything runs, not with a traceback after the episode was simulated.
Shared by :mod:`vfix.cli` and :mod:`vfix.stress.command`; it imports nothing of vfix.
(:func:`tcp_port`, not a path, is here for the same reason: a bad value stops at once.)
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path


def output_folder(text: str) -> Path:
    """An argparse ``type``: the folder a command writes into, created if missing.

    Args:
        text: The path as given.

    Returns:
        ``Path(text)``, unchanged (relative stays relative).

    Raises:
        argparse.ArgumentTypeError: ``text`` is empty, names an existing non-folder, or
            a folder that does not exist and cannot be created (its nearest existing
            ancestor is not a folder, or not writable).
    """
    if not text:
        raise argparse.ArgumentTypeError("expected a folder path, got ''")
    path = Path(text)
    _check_writable_folder(path, "output folder")
    return path


def output_file(text: str) -> Path:
    """An argparse ``type``: a file a command writes (not an existing folder), in a
    folder that exists or can be created.

    Args:
        text: The path as given.

    Returns:
        ``Path(text)``, unchanged.

    Raises:
        argparse.ArgumentTypeError: ``text`` is empty, ends in a separator, names a
            folder, or its folder cannot be written (as :func:`output_folder`).
    """
    path = Path(text)
    if not text or text.endswith(("/", os.sep)) or not path.name or path.is_dir():
        raise argparse.ArgumentTypeError(
            f"expected a file name, got {text!r}"
            + (" (a folder; give a file in it)" if text and path.is_dir() else "")
        )
    _check_writable_folder(path.parent, f"cannot write {text!r}")
    return path


def image_file(text: str) -> Path:
    """An argparse ``type``: an :func:`output_file` matplotlib can save (format by suffix).

    Raises:
        argparse.ArgumentTypeError: The suffix is not a format matplotlib saves, or as
            :func:`output_file`.
    """
    # Imported only when a path is checked: `vfix --help` does not load matplotlib.
    from matplotlib.backend_bases import FigureCanvasBase

    formats = sorted(FigureCanvasBase.get_supported_filetypes())
    path = Path(text)
    if path.suffix.lower().removeprefix(".") not in formats:
        raise argparse.ArgumentTypeError(
            f"expected an image file name ending in one of "
            f"{', '.join('.' + f for f in formats)}, got {text!r}"
        )
    return output_file(text)


def tcp_port(text: str) -> int:
    """An argparse ``type``: a TCP port in [0, 65535] (out of range, the server thread
    died and ``vfix view`` waited for it forever).
    """
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if port < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {port}")
    if port > 65535:
        raise argparse.ArgumentTypeError(f"a TCP port is at most 65535, got {port}")
    return port


def _check_writable_folder(path: Path, what: str) -> None:
    """Refuse ``path`` unless it is a folder, or can be made one, that we may write in.

    Raises:
        argparse.ArgumentTypeError: ``what``, then the part of the path at fault.
    """
    if path.exists() or path.is_symlink():  # a dangling link cannot be made a folder
        if not path.is_dir():
            raise argparse.ArgumentTypeError(
                f"{what}: {str(path)!r} exists and is not a folder; give a folder or a new path"
            )
        if not os.access(path, os.W_OK | os.X_OK):
            raise argparse.ArgumentTypeError(f"{what}: no permission to write in {str(path)!r}")
        return
    # exists() is False for a path under a file (ENOTDIR): find the part that exists.
    ancestor = next(p for p in path.absolute().parents if p.exists())
    if not ancestor.is_dir():
        raise argparse.ArgumentTypeError(
            f"{what}: cannot create {str(path)!r}: {str(ancestor)!r} exists and is not a folder"
        )
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(
            f"{what}: cannot create {str(path)!r}: no permission to write in {str(ancestor)!r}"
        )

"""``vfix view TARGET``: a live page for a scenario file, a replay for a run directory."""

from __future__ import annotations

from pathlib import Path

from vfix.viewer.live_page import LiveViewer
from vfix.viewer.live_session import LiveSession
from vfix.viewer.replay_page import ReplayViewer
from vfix.viewer.run_recording import load_run


def open_viewer(
    target: str | Path,
    *,
    controller: str = "qp",
    seed: int | None = None,
    host: str = "127.0.0.1",
    port: int = 0,
) -> LiveViewer | ReplayViewer:
    """Start the page for ``target`` (not yet serving: call ``start()`` or use ``with``).

    Args:
        target: A scenario file (live teleoperation) or a directory ``vfix run`` wrote
            (replay).
        controller: The live page's first controller.
        seed: The live scenario's marking seed; None: the scenario's.
        host: Interface to listen on.
        port: Port to listen on; 0 picks a free one.

    Raises:
        ViewerError: A run directory that cannot be replayed.
        ScenarioError, UnknownBackendError, MarkingError, InvalidStartError: As
            :class:`LiveSession`.
    """
    path = Path(target)
    if path.is_dir():
        return ReplayViewer(load_run(path), host=host, port=port)
    return LiveViewer(LiveSession(path, controller, seed=seed), host=host, port=port)

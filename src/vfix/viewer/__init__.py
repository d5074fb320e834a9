"""The browser viewer: live teleoperation of a scenario, and replay of a run directory.

``vfix view SCENARIO`` serves a page (viser) where a draggable handle is the surgeon's
hand and the episode's own cycle runs live at 1 kHz (:class:`LiveSession`,
:class:`LiveViewer`); ``vfix view RUN_DIR`` replays what ``vfix run`` wrote
(:func:`load_run`, :class:`ReplayViewer`). viser is an optional dependency
(``vfix[viewer]``), imported when a page starts.
"""

from vfix.viewer.handle_hand import HandleHand
from vfix.viewer.live_frame import LiveFrame
from vfix.viewer.live_page import LiveViewer
from vfix.viewer.live_session import LiveSession
from vfix.viewer.replay_page import ReplayViewer
from vfix.viewer.run_recording import RunRecording, load_run
from vfix.viewer.serve import open_viewer

__all__ = [
    "HandleHand",
    "LiveFrame",
    "LiveSession",
    "LiveViewer",
    "ReplayViewer",
    "RunRecording",
    "load_run",
    "open_viewer",
]

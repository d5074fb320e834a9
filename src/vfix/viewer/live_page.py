"""``vfix view SCENARIO``: the live page, a viser server around a :class:`LiveSession`.

The page shows the scene (:class:`~vfix.viewer.scene_view.SceneView`), a draggable handle
(the tip goal), the master force as an arrow, and a panel with the minimum distance, the
controller's status, the RCM error, the real-time factor and the judge's collisions; its
buttons switch controller, pause, reset, mark the tip, close a fixture from the marks,
and remove or replace a fixture. Every tab sees the same simulation (one GUI, shared); a
tab closed is a client gone, nothing else changes. A page action that fails shows its
typed error on the page (errors that are not :class:`~vfix.errors.VfixError` are wrapped
in :class:`~vfix.errors.ViewerError`) and never reaches the simulation thread.

Tests and scripts drive the same handlers through :meth:`LiveViewer.press` and
:meth:`LiveViewer.set_handle`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from vfix._log import logger
from vfix.control.registry import CONTROLLER_NAMES
from vfix.errors import InvalidInputError, VfixError, ViewerError
from vfix.viewer.live_frame import LiveFrame
from vfix.viewer.live_session import LiveSession
from vfix.viewer.scene_view import SceneView, import_viser

#: Refresh rate of the scene [Hz], and of the panel's text (re-laid out by the page:
#: costly in a software-rendered browser) [Hz].
REFRESH_HZ, TEXT_HZ = 30.0, 5.0
#: The buttons of the panel, in order.
BUTTONS = (
    "Pause", "Resume", "Reset", "Mark point", "Close fixture", "Clear marks",
    "Remove fixture", "Replace fixture",
)  # fmt: skip


def _fmt_mm(x: float) -> str:
    return "none" if not np.isfinite(x) else f"{x * 1e3:.2f} mm"


def status_markdown(f: LiveFrame) -> str:
    """The panel's readings of ``f`` as markdown."""
    keep_up = (
        f"{f.realtime_factor:.2f}x"
        if f.realtime_factor >= 0.95 or f.paused
        else f"**{f.realtime_factor:.2f}x: this host cannot keep up with 1 kHz**"
    )
    lines = [
        f"**t** {f.t_s:.2f} s{' (paused)' if f.paused else ''} · real time {keep_up}",
        f"**controller** {f.controller}: {f.status}"
        + (f" ({f.message})" if f.message else "")
        + f" · {f.fallback_cycles} fallback cycles since the reset",
        f"**min distance** {_fmt_mm(f.min_distance_m)} · "
        f"**RCM error** {f.rcm_error_m * 1e3:.3f} mm",
        f"**judge (MuJoCo)** fixture {_fmt_mm(f.fixture_distance_m)}, {f.fixture_collisions} "
        f"collisions · organs {_fmt_mm(f.clearance_m)}, {f.organ_collisions} collisions",
        f"**force** {np.linalg.norm(f.force_n):.3f} N · **marks** {f.marks}",
    ]
    if f.error:
        lines.append(f"**simulation error** {f.error} (Reset resumes)")
    return "  \n".join(lines)


def fixtures_markdown(f: LiveFrame) -> str:
    """The list of the live fixtures as markdown."""
    if not f.fixtures:
        return "**fixtures**: none"
    rows = [
        f"- `{n}`" + (" **active**" if n in f.active else "")
        + ("" if n in f.judged else " (not judged by MuJoCo: marked live)")
        for n in f.fixtures
    ]  # fmt: skip
    return "**fixtures**\n\n" + "\n".join(rows)


class LiveViewer:
    """The live page of a :class:`LiveSession`.

    Args:
        session: The simulation (started and stopped with the viewer).
        host: Interface to listen on; ``port``: 0 picks a free port.
    """

    def __init__(self, session: LiveSession, *, host: str = "127.0.0.1", port: int = 0) -> None:
        self.session, self.host, self.requested_port = session, host, port
        self.server: Any = None
        self.last_error = ""
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._handlers: dict[str, Callable[[], str]] = {}

    # --- lifecycle ------------------------------------------------------------------
    def start(self) -> LiveViewer:
        """Start the server, the page and the simulation; returns self."""
        viser = import_viser()
        self.server = viser.ViserServer(host=self.host, port=self.requested_port, verbose=False)
        self.view = SceneView(self.server, self.session.runner.scene)
        self._build_gui()
        self.session.start()
        self._thread = threading.Thread(target=self._refresh, name="vfix-live-page", daemon=True)
        self._thread.start()
        logger.info("live viewer at %s", self.url)
        return self

    def stop(self) -> None:
        """Stop the page refresh, the simulation and the server (threads joined)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
        self.session.stop()
        if self.server is not None:
            self.server.stop()

    def __enter__(self) -> LiveViewer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def port(self) -> int:
        """The port the server listens on."""
        return int(self.server.get_port())

    @property
    def url(self) -> str:
        """The page's address."""
        return f"http://{self.host}:{self.port}"

    # --- the page -------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui, s = self.server.gui, self.session
        gui.configure_theme(control_width="large")
        gui.add_markdown(f"### vfix live: {s.scenario.name}")
        self._status = gui.add_markdown(status_markdown(s.frame))
        self._error = gui.add_markdown("")
        self._controller = gui.add_dropdown(
            "Controller", CONTROLLER_NAMES, initial_value=s.runner.controller_name
        )
        self._controller.on_update(lambda _: self._guarded("Controller", self._switch))
        acts = {
            "Pause": lambda: (s.set_paused(True), "paused")[1],
            "Resume": lambda: (s.set_paused(False), "running")[1],
            "Reset": self._reset,
            "Mark point": lambda: "marked " + np.array2string(s.mark_point(), precision=4),
            "Close fixture": lambda: f"added fixture {s.close_fixture().name!r}",
            "Clear marks": lambda: (s.clear_marks(), "marks cleared")[1],
            "Remove fixture": lambda: f"removed {s.remove_fixture(self._selected()).name!r}",
            "Replace fixture": lambda: f"replaced {s.replace_fixture(self._selected()).name!r}",
        }
        for label in BUTTONS:
            self._handlers[label] = acts[label]
            if label == "Remove fixture":
                names = s.frame.fixtures or ("",)
                self._pick = gui.add_dropdown("Fixture", names, initial_value=names[0])
            button = gui.add_button(label)
            button.on_click(lambda _, label=label: self._guarded(label, self._handlers[label]))
        self._fixture_list = gui.add_markdown(fixtures_markdown(s.frame))
        self._done = gui.add_markdown("")
        tip = s.frame.tip_m
        self._handle = self.server.scene.add_transform_controls(
            "/handle", scale=0.08, disable_rotations=True, position=tuple(tip)
        )
        self._handle.on_update(
            lambda _: self._guarded("handle", lambda: self._goal(self._handle.position))
        )
        self._version, self._next_text = -1, 0.0

    def _selected(self) -> str:
        name = self._pick.value
        if not name:
            raise InvalidInputError("no fixture to act on: the set is empty")
        return name

    def _switch(self) -> str:
        current = self.session.runner.controller_name
        if self._controller.value == current:  # the page showing the session's own again
            return ""
        try:
            self.session.set_controller(self._controller.value)
        except Exception:
            self._controller.value = current  # the page shows what runs, not what failed
            raise
        return f"controller {self._controller.value}"

    def _reset(self) -> str:
        self.session.reset()
        self._handle.position = tuple(self.session.hand.goal_m)
        return "reset"

    def _goal(self, position) -> str:
        try:
            self.session.set_goal(position)
        except Exception:
            self._handle.position = tuple(self.session.hand.goal_m)  # back where the goal is
            raise
        return ""

    def _guarded(self, what: str, fn: Callable[[], str]) -> str:
        """Run a page action; a failure becomes a typed error on the page, never more."""
        try:
            done = fn()
        except VfixError as e:
            return self._show_error(what, e)
        except Exception as e:  # a bug in an action must not take the page down
            logger.exception("page action %r failed", what)
            return self._show_error(what, ViewerError(f"{type(e).__name__}: {e}"))
        self.last_error = ""
        self._error.content = ""
        if done:
            self._done.content = done
        return done

    def _show_error(self, what: str, e: Exception) -> str:
        self.last_error = f"{type(e).__name__}: {e}"
        self._error.content = f"**{what} failed: {type(e).__name__}**: {e}"
        return self.last_error

    # --- for tests and scripts ------------------------------------------------------
    def press(self, label: str) -> str:
        """Press the panel button ``label`` as the page does.

        Returns:
            What the page says it did, or the error it shows (``last_error``).

        Raises:
            InvalidInputError: No such button (lists them).
        """
        if label not in self._handlers:
            raise InvalidInputError(f"no button {label!r}; buttons: {list(BUTTONS)}")
        return self._guarded(label, self._handlers[label])

    def set_handle(self, position_m) -> str:
        """Move the handle (the tip goal) to ``position_m`` [m] as a drag on the page does.

        Returns:
            "" or the error the page shows.
        """
        result = self._guarded("handle", lambda: self._goal(position_m))
        if not result:
            self._handle.position = tuple(float(x) for x in position_m)
        return result

    def select_fixture(self, name: str) -> None:
        """Select ``name`` in the fixture dropdown (for Remove / Replace)."""
        self._pick.value = name

    # --- refresh --------------------------------------------------------------------
    def _refresh(self) -> None:
        last: LiveFrame | None = None
        while not self._stop.wait(1.0 / REFRESH_HZ):
            frame = self.session.frame
            if frame is last:
                continue
            try:
                self._draw(frame, last)
            except Exception:  # a drawing bug must not stop the page or the simulation
                logger.exception("page refresh failed")
            last = frame

    def _draw(self, f: LiveFrame, last: LiveFrame | None) -> None:
        fs = self.session.runner.fixture_set
        with self.server.atomic():
            self.view.set_geom_poses(f.geom_xpos, f.geom_xmat)
            self.view.set_tip(f.tip_m)
            self.view.set_force(f.tip_m, f.force_n)
            self.view.set_fixtures(fs, f.active, dict(fs.motions_snapshot()[1]))
            if f.cycles == 0 or time.monotonic() >= self._next_text:
                self._next_text = time.monotonic() + 1.0 / TEXT_HZ
                self._status.content = status_markdown(f)
            if last is None or (f.fixtures, f.active, f.judged) != (
                last.fixtures, last.active, last.judged,
            ):  # fmt: skip
                self._fixture_list.content = fixtures_markdown(f)
            if f.fixture_version != self._version:
                self._version = f.fixture_version
                names = f.fixtures or ("",)
                self._pick.options = names
                if self._pick.value not in names:
                    self._pick.value = names[0]

"""``vfix view RUN_DIR``: replay of a recorded episode with a time slider.

The arm is put at the recorded joint angles of the cycle under the slider (MuJoCo's
kinematics place every geom; moving organs and their fixtures go where their motion has
them at that time), and the panel shows that cycle's quantities, the ones of the run's
plots: the judge's fixture distance and clearance, the controller's distance, the RCM
error, the master force and the controller's status, with charts over the whole run.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import mujoco
import numpy as np

from vfix._log import logger
from vfix.sim.episode_scene import attached_fixtures
from vfix.viewer.run_recording import RunRecording
from vfix.viewer.scene_view import SceneView, import_viser

#: Points per chart (the run is subsampled to this many).
CHART_POINTS = 1500


def _mm(x: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(x), x * 1e3, np.nan)


class ReplayViewer:
    """The replay page of a :class:`RunRecording`.

    Args:
        recording: The run; ``host`` / ``port`` as :class:`~vfix.viewer.LiveViewer`.
    """

    def __init__(self, recording: RunRecording, *, host: str = "127.0.0.1", port: int = 0):
        self.recording, self.host, self.requested_port = recording, host, port
        self.scene = recording.scene()
        self._attached = attached_fixtures(recording.scenario)
        self.server: Any = None
        self.playing = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    def start(self) -> ReplayViewer:
        """Start the server and the page; returns self."""
        viser = import_viser()
        rec = self.recording
        self.server = viser.ViserServer(host=self.host, port=self.requested_port, verbose=False)
        self.view = SceneView(self.server, self.scene)
        self.view.set_fixtures(rec.fixtures)
        gui = self.server.gui
        gui.add_markdown(
            f"### vfix replay: {rec.scenario.name} / {rec.metrics.get('controller', '?')}"
        )
        dt = float(np.median(np.diff(rec.t))) if len(rec.t) > 1 else 1e-3
        self.slider = gui.add_slider(
            "t [s]", min=float(rec.t[0]), max=float(rec.t[-1]), step=dt,
            initial_value=float(rec.t[0]),
        )  # fmt: skip
        self.slider.on_update(lambda _: self.show(self.slider.value))
        play, pause = gui.add_button("Play"), gui.add_button("Pause")
        play.on_click(lambda _: setattr(self, "playing", True))
        pause.on_click(lambda _: setattr(self, "playing", False))
        self._readings = gui.add_markdown("")
        self._charts(viser)
        self.show(float(rec.t[0]))
        self._thread = threading.Thread(target=self._play, name="vfix-replay", daemon=True)
        self._thread.start()
        return self

    def _charts(self, viser: Any) -> None:
        rec, c = self.recording, self.recording.columns
        pick = np.unique(np.linspace(0, len(rec.t) - 1, CHART_POINTS).astype(int))
        t = rec.t[pick]
        force = np.linalg.norm(np.column_stack([c[f"force_{a}_n"] for a in "xyz"]), axis=1)
        charts = (
            ("distance [mm]", ("fixture (judge)", "controller", "organ clearance"),
             (c["fixture_distance_m"], c["controller_distance_m"], c["clearance_m"]), _mm),
            ("RCM error [mm]", ("RCM error",), (c["rcm_error_m"],), _mm),
            ("master force [N]", ("|F|",), (force,), np.asarray),
        )  # fmt: skip
        colours = ("#1f77b4", "#ff7f0e", "#2ca02c")
        for title, labels, ys, scale in charts:
            series = [viser.uplot.Series(label="t [s]")] + [
                viser.uplot.Series(label=lab, stroke=col, width=1.5)
                for lab, col in zip(labels, colours, strict=False)
            ]
            data = (t, *(scale(y[pick]) for y in ys))
            self.server.gui.add_uplot(
                data, tuple(series), title=title, aspect=2.0,
                scales={"x": viser.uplot.Scale(time=False)},  # seconds, not dates
            )  # fmt: skip

    def show(self, t_s: float) -> None:
        """Put the scene and the readings at the recorded cycle at ``t_s`` [s]."""
        rec = self.recording
        k = rec.index_at(t_s)
        c = rec.columns
        with self._lock:
            scene = self.scene
            scene.data.qpos[:] = rec.q[k]
            moved = scene.move_organs(rec.t[k]) if scene.has_moving_organs else {}
            mujoco.mj_kinematics(scene.model, scene.data)
            poses = {f: moved[o] for f, o in self._attached.items() if o in moved}
            tip = np.array([c[f"tip_{a}_m"][k] for a in "xyz"])
            force = np.array([c[f"force_{a}_n"][k] for a in "xyz"])
            with self.server.atomic():
                self.view.set_geom_poses(scene.data.geom_xpos, scene.data.geom_xmat)
                self.view.set_fixtures(rec.fixtures, poses=poses)
                self.view.set_tip(tip)
                self.view.set_force(tip, force)
                self._readings.content = self.readings(k)
        self.index = k

    def readings(self, k: int) -> str:
        """The panel's text for cycle ``k``."""
        c = self.recording.columns

        def mm(name: str) -> str:
            x = c[name][k]
            return f"{x * 1e3:.2f} mm" if np.isfinite(x) else "none"

        f = np.array([c[f"force_{a}_n"][k] for a in "xyz"])
        return "  \n".join(
            [
                f"**t** {c['t_s'][k]:.3f} s · **status** {self.recording.status[k]}",
                f"**fixture distance (judge)** {mm('fixture_distance_m')} · "
                f"**controller** {mm('controller_distance_m')}",
                f"**organ clearance** {mm('clearance_m')} · **RCM error** "
                f"{c['rcm_error_m'][k] * 1e3:.3f} mm · **force** {np.linalg.norm(f):.3f} N",
            ]
        )

    def _play(self) -> None:
        rec, last = self.recording, time.perf_counter()
        while not self._stop.wait(1.0 / 30.0):
            now = time.perf_counter()
            if self.playing:
                t = self.slider.value + (now - last)
                if t >= rec.t[-1]:
                    t, self.playing = float(rec.t[-1]), False
                try:
                    self.slider.value = float(t)  # its on_update moves the scene
                except Exception:  # the page must outlive a drawing bug
                    logger.exception("replay step failed")
            last = now

    def stop(self) -> None:
        """Stop the player thread and the server."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
        if self.server is not None:
            self.server.stop()

    @property
    def url(self) -> str:
        """The page's address."""
        return f"http://{self.host}:{self.server.get_port()}"

    def __enter__(self) -> ReplayViewer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

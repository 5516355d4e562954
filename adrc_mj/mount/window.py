"""The mount in a window: MuJoCo's passive viewer (``mujoco.viewer.launch_passive``), paced to real time.

:class:`MountViewer` is what ``TelescopeMountEnv(render_mode="human")`` draws into, and what ``adrc-mj view``
(:func:`adrc_mj.front.viewer.view`) replays the ADR controller in. The picture is the video's
(:mod:`adrc_mj.mount.render`): the azimuth motion is exaggerated in a copy of the model and data that the simulation
never reads (``exaggerate``, default x1000, view only), and the video's overlay (time, true azimuth and error, the
controller, the exaggeration label, the error's strip chart) is drawn into an image that the viewer lays over the
scene.

**Pacing.** The window is synced ``fps`` times per second of simulated time (30; syncing every 1 ms control
period would cost far more than the simulation), and each sync waits until the wall clock has caught up with the
simulated time, so the mount moves in real time. A run slower than real time (rendering on a CPU) is re-timed
rather than rushed: no burst of frames to catch up.

**The window** opens on the scene's fixed camera (Esc: the free camera, then mouse drag to turn it; Tab and
Shift+Tab: MuJoCo's panels). Closing it makes :attr:`MountViewer.closed` true: a loop of env steps should stop
there. It needs a display: without one, opening it raises a RuntimeError that says so and points to ``adrc-mj
video``.
"""
from __future__ import annotations

import copy
import threading
import time
import warnings

import mujoco
import numpy as np

from adrc_mj.mount.render import Overlay, azimuth_addresses, check_view, exaggerated_view, exaggeration_label

__all__ = ["FPS", "MountViewer"]

#: Window syncs per second of simulated time.
FPS = 30
# A frame this late on the wall clock restarts the pacing from now, instead of racing to catch up.
MAX_LAG = 0.1


class MountViewer:
    """A window on the mount, opened by the first :meth:`show`.

    ``exaggerate``: factor on the azimuth joint angles in the view (1: true scale); ``observer`` and ``omega_o``
    (None: Table 3's for the observer) name the controller in the overlay, as the video does (without
    ``observer``, the overlay says the policy is the caller's); ``fps``: syncs per second of simulated time.
    Bad values raise ValueError as :func:`adrc_mj.front.video.render_video` does.
    """

    def __init__(self, exaggerate: float = 1000.0, observer: str | None = None, omega_o: float | None = None,
                 fps: int = FPS):
        self.omega_o, self.fps, self.exaggerate = check_view(observer or "reso", omega_o, fps, exaggerate)
        self.observer = observer
        self._handle = self._handover = None
        self._threads = ()
        self._closed = False

    @property
    def closed(self) -> bool:
        """True once the window was closed, by its user or by :meth:`close` (never before it opened)."""
        if not self._closed and self._handle is not None and not self._handle.is_running():
            self._closed = True
        return self._closed

    def _open(self, model) -> None:
        self._require_display()
        import mujoco.viewer

        # the view's own model and data: the viewer's panels may change options, perturb bodies or reset its
        # data, and none of that may reach the simulation
        self._model = copy.deepcopy(model)
        self._view = mujoco.MjData(self._model)
        self._az = azimuth_addresses(self._model)
        before = set(threading.enumerate())
        self._handle = mujoco.viewer.launch_passive(self._model, self._view, show_left_ui=False,
                                                    show_right_ui=False)
        # the window's thread, joined on close: left running, it frees its GL context while the interpreter's
        # exit terminates GLFW, and about one exit in ten crashed (segmentation fault) on Xvfb
        self._threads = set(threading.enumerate()) - before
        with self._handle.lock():
            self._handle.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            self._handle.cam.fixedcamid = self._model.camera("fixed").id
        # the keys to know; also, MuJoCo 4.1's viewer draws no overlay image while it has no overlay text
        self._handle.set_texts((mujoco.mjtFontScale.mjFONTSCALE_100, mujoco.mjtGridPos.mjGRID_BOTTOMLEFT,
                                "Esc\nTab, Shift+Tab", "free camera (then drag to turn it)\nMuJoCo's panels"))
        vp = self._handle.viewport
        self._size = (vp.width, vp.height)
        self._overlay = None
        self._t_last = np.inf  # the first frame starts the clock
        self._handover = _Handover(self._handle)

    @staticmethod
    def _require_display() -> None:
        # launch_passive initialises GLFW on its own thread and, if that fails, waits forever for a window
        import glfw

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", glfw.GLFWError)  # reported below, as one error
            try:
                ok = glfw.init()
            except glfw.GLFWError:  # glfw.ERROR_REPORTING = "raise"
                ok = False
        if not ok:
            why = (glfw.get_error()[1] or b"glfw.init() failed").decode(errors="replace")
            raise RuntimeError(f"the interactive viewer needs a display, and no window could be opened (GLFW: "
                               f"{why}). Without a display, render a video instead: `adrc-mj video` (or "
                               "render_mode='rgb_array')")

    def _new_overlay(self):
        w, h = self._size
        label = exaggeration_label(self.exaggerate)
        draw = Overlay(w, h, ("fixed",), label, self.observer or "reso", self.omega_o, self.fps)
        if self.observer is None:
            draw.title = "policy: the caller's (gymnasium env)"
        return draw

    def _overlay_images(self, vp, t: float, q: float, e: float) -> list:
        """The video's overlay, laid out for the window's size, drawn on black and cut into its two boxes (the
        text panel with the strip chart, top left; the exaggeration label, top right), placed at the window's
        corners."""
        d = self._overlay
        x, y, cw, ch = d.chart
        # only the rows of the two boxes, a third of the window: the camera name below is clipped away
        img = d(np.zeros((y + ch + d.pad, self._size[0], 3), np.uint8), t, q, e)
        panel = img[:, :max(d.text_w + 2 * d.pad, x + cw + d.pad)]
        label_left = int(np.flatnonzero(img[0].any(axis=1))[0])  # row 0 is black but for the label's box
        label = img[:2 * d.pad + d.line_h, label_left:]
        return [(mujoco.MjrRect(0, vp.height - panel.shape[0], panel.shape[1], panel.shape[0]), panel),
                (mujoco.MjrRect(vp.width - label.shape[1], vp.height - label.shape[0], label.shape[1],
                                label.shape[0]), label)]

    def show(self, model, data, t: float, e: float) -> bool:
        """Show ``data`` (of ``model``), the state at simulated time ``t`` with true tracking error ``e`` (rad),
        if a frame is due; before a frame, sleep until the wall clock has caught up with ``t``. A ``t`` earlier
        than the last one (a reset) restarts the clock and the strip chart. Returns False once the window is
        closed (then it does nothing)."""
        if self.closed:
            return False
        if self._handle is None:
            self._open(model)
        now = time.perf_counter()
        if t < self._t_last:
            self._wall0, self._t0, self._next = now, t, t
            self._overlay = self._new_overlay()
        self._t_last = t
        if t < self._next:
            return True
        wait = self._wall0 + (t - self._t0) - now
        if wait < -MAX_LAG:
            self._wall0, self._t0 = now, t
        elif wait > 0:
            time.sleep(wait)
        self._next = self._t0 + (np.floor((t - self._t0) * self.fps + 1e-9) + 1) / self.fps
        with self._handle.lock():
            exaggerated_view(self._model, self._view, data, self._az, self.exaggerate)
        self._handle.sync()
        vp = self._handle.viewport
        if vp is None:  # the window was closed since the check above
            return not self.closed
        self._handover.put(self._overlay_images(vp, t, float(data.qpos[self._az[0]]), e))
        return not self.closed

    def close(self) -> None:
        """Close the window (it returns once the viewer's render loop has stopped)."""
        if self._handover is not None:
            self._handover.stop()  # first: it may not call into the viewer once that is gone
        if self._handle is not None and not self._closed:
            self._handle.close()
        for thread in self._threads:
            thread.join()
        self._closed = True


class _Handover:
    """Hands the latest overlay images to the viewer from a thread of its own. ``set_images`` waits until the
    window's render loop has taken the previous ones, a whole frame of the window's (a quarter of a second on a
    busy CPU's Mesa), and the simulation must not wait with it; images not yet handed over when newer ones come
    are dropped."""

    def __init__(self, handle):
        self._handle, self._images, self._stop = handle, None, False
        self._cond = threading.Condition()
        self._thread = threading.Thread(target=self._run, name="adrc_mj-overlay", daemon=True)
        self._thread.start()

    def put(self, images: list) -> None:
        with self._cond:
            self._images = images
            self._cond.notify()

    def _run(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._images is not None or self._stop)
                if self._stop:
                    return
                images, self._images = self._images, None
            if self._handle.is_running():
                self._handle.set_images(images)

    def stop(self) -> None:
        with self._cond:
            self._stop = True
            self._cond.notify()
        self._thread.join()

"""How the mount is drawn: MuJoCo's off-screen renderer, the quality presets, the exaggerated azimuth motion and
the overlay (time, true azimuth and error, the controller, a strip chart of the error). The video
(:mod:`adrc_mj.front.video`), the window (:mod:`adrc_mj.mount.window`) and the env's ``rgb_array`` frames draw
with these.

**Motion exaggeration (view only).** The azimuth motion is 2.89e-4 rad (60 arcsec) peak, invisible at any
screen resolution. A view is drawn from a separate ``MjData`` whose azimuth joint angles (``az_motor`` and
``az_flex``) are the true ones times ``exaggerate`` (1000 in the video and the window: the fork swings +-16.6
degrees); the elevation joints are drawn at their true angles (their ~1e-4 rad gravity sag would otherwise show as
a 6 degree tilt of the tube). The simulation state is never touched; every frame says ``azimuth motion x1000
(view only)``. The overlay numbers (time, azimuth angle, tracking error) are the true, unscaled ones.

**Off-screen GL.** ``import adrc_mj`` sets ``MUJOCO_GL=egl`` when it is unset, before MuJoCo is imported (MuJoCo
picks its GL backend then): headless, and on a machine without a GPU EGL runs on Mesa's llvmpipe. It needs, on
Debian/Ubuntu, ``libegl1 libopengl0 libegl-mesa0 libgl1-mesa-dri``.
"""
from __future__ import annotations

import copy
import math
import os

import mujoco
import numpy as np

from adrc_mj.core.metrics import ARCSEC
from adrc_mj.core.observers import check_omega, parse_name
from adrc_mj.core.paper import paper_omega

__all__ = ["QUALITIES", "EGL_PACKAGES", "make_renderer", "view_model", "set_flags", "azimuth_addresses",
           "exaggerated_view", "exaggeration_label", "Overlay", "check_view"]

#: Visual quality presets: shadow-map size (0: no shadows), multisamples (anti-aliasing), reflections. On Mesa's
#: llvmpipe (CPU) shadows and multisampling each cost about as much as the plain scene and together more than
#: their sum, so ``"medium"`` (the default) keeps the shadows, which show the fork turning, and drops the
#: multisampling; ``"low"`` is the reverse (smooth edges, no shadows); ``"high"`` is MuJoCo's defaults (the
#: scene as authored: 4096 px shadows, 4x multisampling, floor reflection). ``scripts/bench_render.py`` measures.
QUALITIES = {
    "low": dict(shadowsize=0, offsamples=4, reflection=False),
    "medium": dict(shadowsize=512, offsamples=0, reflection=False),  # 1024 px: 20 % slower, the same look
    "high": dict(shadowsize=4096, offsamples=4, reflection=True),
}
#: Debian/Ubuntu packages that headless EGL rendering needs (Mesa llvmpipe when there is no GPU).
EGL_PACKAGES = ("libegl1", "libopengl0", "libegl-mesa0", "libgl1-mesa-dri")

AZIMUTH_JOINTS = ("az_motor", "az_flex")


def azimuth_addresses(model: mujoco.MjModel) -> np.ndarray:
    """The ``qpos`` addresses of :data:`AZIMUTH_JOINTS`, the joints a view exaggerates."""
    return np.array([model.jnt_qposadr[model.joint(n).id] for n in AZIMUTH_JOINTS])


def exaggerated_view(model: mujoco.MjModel, view: mujoco.MjData, data: mujoco.MjData, az: np.ndarray,
                     exaggerate: float) -> None:
    """Pose ``view`` as ``data`` with the azimuth angles ``az`` scaled by ``exaggerate`` about the model's zero
    (module doc), and compute its kinematics for drawing."""
    view.qpos[:] = data.qpos
    view.qpos[az] = model.qpos0[az] + exaggerate * (data.qpos[az] - model.qpos0[az])
    mujoco.mj_forward(model, view)


def exaggeration_label(exaggerate: float) -> str:
    """The label every exaggerated frame carries."""
    return "true scale (motion x1)" if exaggerate == 1 else f"azimuth motion x{exaggerate:g} (view only)"


def make_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """A ``mujoco.Renderer``; if no off-screen GL context can be made, the error names the packages."""
    try:
        return mujoco.Renderer(model, height, width)
    except Exception as exc:  # noqa: BLE001 (MuJoCo raises several kinds when no GL context can be made)
        raise RuntimeError(
            f"off-screen rendering failed with MUJOCO_GL={os.environ.get('MUJOCO_GL')!r} ({exc}). Headless "
            f"rendering needs EGL: on Debian/Ubuntu `apt-get install {' '.join(EGL_PACKAGES)}` (Mesa's llvmpipe "
            "renders on the CPU when there is no GPU).") from exc


def view_model(model: mujoco.MjModel, quality: str, width: int, height: int) -> mujoco.MjModel:
    """A copy of the env's model with the visual quality preset and an off-screen buffer of the view's size
    (cleared every frame: no larger than needed); the simulation's model is not touched."""
    q = QUALITIES[quality]
    m = copy.deepcopy(model)
    m.vis.quality.shadowsize = max(q["shadowsize"], 1)
    m.vis.quality.offsamples = q["offsamples"]
    m.vis.global_.offwidth, m.vis.global_.offheight = width, height
    return m


def set_flags(renderer: mujoco.Renderer, quality: str) -> None:
    q, flags = QUALITIES[quality], renderer.scene.flags
    flags[mujoco.mjtRndFlag.mjRND_SHADOW] = q["shadowsize"] > 0
    flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = q["reflection"]
    flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = True
    flags[mujoco.mjtRndFlag.mjRND_HAZE] = True


class Overlay:
    """Text panel (time, azimuth angle, true tracking error, observer), the exaggeration label, camera names
    and a strip chart of the error over the last ``window`` seconds, drawn with Pillow."""

    def __init__(self, width: int, height: int, views: tuple[str, ...], label: str, observer: str,
                 omega_o: float, fps: int, window: float = 5.0):
        from PIL import Image, ImageDraw, ImageFont

        self._Image, self._ImageDraw = Image, ImageDraw
        self.w, self.h, self.views = width, height, views
        s = height / 480.0
        self.pad = int(round(8 * s))
        try:
            self.font = ImageFont.load_default(size=max(10, int(round(15 * s))))
            self.small = ImageFont.load_default(size=max(9, int(round(12 * s))))
        except TypeError:  # Pillow < 10.1: bitmap font only
            self.font = self.small = ImageFont.load_default()
        self.label = label
        self.title = f"{observer.upper()} observer, omega_o = {omega_o:g} rad/s"
        self.line_h = int(round(19 * s))
        probe = ImageDraw.Draw(Image.new("RGB", (8, 8)))
        samples = (self.title, "azimuth  +0000.000 arcsec", "error    +0000.0000 arcsec")
        self.text_w = max(probe.textbbox((0, 0), x, font=self.font)[2] for x in samples)
        self.n_hist = max(2, int(round(window * fps)) + 1)
        self.hist = np.full(self.n_hist, np.nan)
        self.window = window
        # strip chart under the text panel (the sky: clear of the mount in every view)
        n_lines = 4
        vw = width // len(views)
        top = 2 * self.pad + self.line_h * n_lines + self.line_h + self.pad
        self.chart = (self.pad, top, min(int(round(240 * s)), int(0.36 * vw)), int(round(60 * s)))
        self.scale = 0.1  # arcsec, grows to the largest |e| seen (never shrinks: the chart does not jump)

    @staticmethod
    def _shade(img: np.ndarray, x0: int, y0: int, x1: int, y1: int) -> None:
        box = img[y0:y1, x0:x1]
        box[...] = (box.astype(np.uint16) * 3 // 8).astype(np.uint8)

    def __call__(self, img: np.ndarray, t: float, q: float, e: float) -> np.ndarray:
        e_as = e * ARCSEC
        self.hist = np.roll(self.hist, -1)
        self.hist[-1] = e_as
        self.scale = max(self.scale, abs(e_as) * 1.1)
        p, lh = self.pad, self.line_h
        lines = (f"t = {t:6.3f} s", f"azimuth  {q * ARCSEC:+8.3f} arcsec", f"error    {e_as:+8.4f} arcsec", self.title)
        self._shade(img, 0, 0, min(self.w, self.text_w + 2 * p), 2 * p + lh * len(lines))
        x, y, cw, ch = self.chart
        self._shade(img, 0, 2 * p + lh * len(lines), min(self.w, x + cw + p), y + ch + p)
        pil = self._Image.fromarray(img)
        d = self._ImageDraw.Draw(pil)
        for i, line in enumerate(lines):
            d.text((p, p + i * lh), line, font=self.font, fill=(235, 235, 235) if i < 3 else (170, 200, 255))
        # exaggeration label, top right, amber
        box = d.textbbox((0, 0), self.label, font=self.font)
        lw = box[2] - box[0]
        d.rectangle((self.w - lw - 3 * p, 0, self.w, 2 * p + lh), fill=(60, 40, 0))
        d.text((self.w - lw - 2 * p, p), self.label, font=self.font, fill=(255, 190, 60))
        # camera names, bottom of each view
        vw = self.w // len(self.views)
        for i, v in enumerate(self.views):
            name = "fixed camera" if v == "fixed" else "tracking camera"
            bb = d.textbbox((0, 0), name, font=self.small)
            d.text(((i + 1) * vw - (bb[2] - bb[0]) - p, self.h - p - (bb[3] - bb[1]) - 2), name, font=self.small,
                   fill=(200, 200, 200))
        if len(self.views) == 2:
            d.line((vw, 2 * p + lh + 2, vw, self.h), fill=(90, 90, 90), width=max(1, self.h // 480))
        # error strip chart: last `window` seconds, symmetric scale
        d.text((x, y - lh), f"error (arcsec), last {self.window:g} s, scale +-{self.scale:.2g}", font=self.small,
               fill=(200, 200, 200))
        d.rectangle((x, y, x + cw, y + ch), outline=(110, 110, 110))
        d.line((x, y + ch // 2, x + cw, y + ch // 2), fill=(80, 80, 80))
        k = np.isfinite(self.hist)
        if k.sum() >= 2:
            xs = x + np.nonzero(k)[0] * (cw / (self.n_hist - 1))
            ys = y + ch / 2 - self.hist[k] / self.scale * (ch / 2)
            d.line(list(zip(xs.tolist(), ys.tolist())), fill=(255, 120, 90), width=max(1, int(round(self.h / 400))))
        return np.asarray(pil)


def check_view(observer: str, omega_o, fps, exaggerate) -> tuple[float, int, float]:
    """``(omega_o, fps, exaggerate)`` of a view of the replay, checked: ``observer`` a known name, ``omega_o`` a
    bandwidth > 0 (None: Table 3's for the observer), ``fps`` frames per simulated second in 1..120,
    ``exaggerate`` the view's motion factor in 1..1e5."""
    parse_name(observer)  # unknown observer: ValueError naming the known ones
    omega_o = paper_omega(observer, "mount") if omega_o is None else check_omega(omega_o)
    if isinstance(fps, bool) or not isinstance(fps, (int, np.integer)) or not 1 <= fps <= 120:
        raise ValueError(f"fps={fps!r} is not allowed: an integer frame rate in 1..120 (30 is the default)")
    if isinstance(exaggerate, bool) or not isinstance(exaggerate, (int, float)) or not (
            math.isfinite(exaggerate) and 1 <= exaggerate <= 1e5):
        raise ValueError(f"exaggerate={exaggerate!r} is not allowed: a motion factor for the view in 1..1e5 "
                         "(1: true scale)")
    return float(omega_o), int(fps), float(exaggerate)

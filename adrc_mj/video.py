"""Off-screen video of the mount tracking the paper's reference: ``mujoco.Renderer`` frames, H.264 MP4.

The closed loop is the experiment replay's (:mod:`adrc_mj.replay`): :class:`~adrc_mj.ADRCPolicy` from
:func:`adrc_mj.replay.make_policy` on :class:`adrc_mj.engine.MountEngine`, one step per 1 ms
control period. A frame is rendered every ``1 / fps`` s of *simulated* time (frame ``i`` shows the state after
step ``round(i / (fps Ts))``), so the video plays in real time.

**Motion exaggeration (view only).** The azimuth motion is 2.89e-4 rad (60 arcsec) peak, invisible at any
screen resolution. The frames are rendered from a separate ``MjData`` whose azimuth joint angles (``az_motor``
and ``az_flex``) are the true ones times ``exaggerate`` (default 1000, so the fork swings +-16.6 degrees); the
elevation joints are drawn at their true angles (their ~1e-4 rad gravity sag would otherwise show as a 6 degree
tilt of the tube). The simulation state is never touched; every frame says ``azimuth motion x1000 (view
only)``. The overlay numbers (time, azimuth angle, tracking error) are the true, unscaled ones.

**Off-screen GL.** ``import adrc_mj`` sets ``MUJOCO_GL=egl`` when it is unset, before MuJoCo is imported (MuJoCo
picks its GL backend then): headless, and on a machine without a GPU EGL runs on Mesa's llvmpipe. It needs, on
Debian/Ubuntu, ``libegl1 libopengl0 libegl-mesa0 libgl1-mesa-dri``.

**Render cost.** The default ``quality="medium"`` (512 px shadow map, no multisampling, no reflections, see
:data:`QUALITIES`) keeps a 640x480 frame under 50 ms on a 2-core CPU with Mesa llvmpipe;
``scripts/bench_render.py`` measures every size, camera layout and preset.

Example::

    from adrc_mj.video import render_video
    info = render_video("mount.mp4", observer="reso", seconds=10, size=(1280, 720), camera="both")
    print(info["ms_per_frame"])
"""
from __future__ import annotations

import copy
import math
import os
import time
from pathlib import Path

import mujoco
import numpy as np

from .metrics import ARCSEC

__all__ = ["SIZES", "CAMERAS", "QUALITIES", "EGL_PACKAGES", "make_renderer", "iter_frames", "render_video",
           "render_still"]

#: Allowed frame sizes (width, height).
SIZES = ((640, 480), (1280, 720))
#: ``"fixed"``: the scene's fixed camera (whole mount); ``"track"``: the camera following the tube;
#: ``"both"``: the two side by side, each half the frame width.
CAMERAS = ("fixed", "track", "both")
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
_SIZE_CHOICES = " or ".join(f"{w}x{h}" for w, h in SIZES)
# Least time a frame takes (simulation and rendering; a GPU's EGL, where a 2-core CPU's Mesa takes 40-60 ms): a
# video whose frames would take longer than ADRC_MJ_MAX_SECONDS even at this speed is refused before it starts.
FRAME_SECONDS = 0.005


# ---------------------------------------------------------------------------------------------- rendering


def make_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """A ``mujoco.Renderer``; if no off-screen GL context can be made, the error names the packages."""
    try:
        return mujoco.Renderer(model, height, width)
    except Exception as exc:  # noqa: BLE001 (MuJoCo raises several kinds when no GL context can be made)
        raise RuntimeError(
            f"off-screen rendering failed with MUJOCO_GL={os.environ.get('MUJOCO_GL')!r} ({exc}). Headless "
            f"rendering needs EGL: on Debian/Ubuntu `apt-get install {' '.join(EGL_PACKAGES)}` (Mesa's llvmpipe "
            "renders on the CPU when there is no GPU).") from exc


def _view_model(model: mujoco.MjModel, quality: str, width: int, height: int) -> mujoco.MjModel:
    """A copy of the env's model with the visual quality preset and an off-screen buffer of the view's size
    (cleared every frame: no larger than needed); the simulation's model is not touched."""
    q = QUALITIES[quality]
    m = copy.deepcopy(model)
    m.vis.quality.shadowsize = max(q["shadowsize"], 1)
    m.vis.quality.offsamples = q["offsamples"]
    m.vis.global_.offwidth, m.vis.global_.offheight = width, height
    return m


def _set_flags(renderer: mujoco.Renderer, quality: str) -> None:
    q, flags = QUALITIES[quality], renderer.scene.flags
    flags[mujoco.mjtRndFlag.mjRND_SHADOW] = q["shadowsize"] > 0
    flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = q["reflection"]
    flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = True
    flags[mujoco.mjtRndFlag.mjRND_HAZE] = True


# ---------------------------------------------------------------------------------------------- overlay


class _Overlay:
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


# ---------------------------------------------------------------------------------------------- arguments


def _check_args(observer, omega_o, seconds, fps, size, camera, exaggerate, quality, seed):
    from .observers import parse_name
    from .paper import paper_omega
    from .validation import check_seed, check_time

    parse_name(observer)  # unknown observer: ValueError naming the known ones
    if omega_o is None:
        omega_o = paper_omega(observer, "mount")
    elif isinstance(omega_o, bool) or not isinstance(omega_o, (int, float)) or not (
            math.isfinite(omega_o) and omega_o > 0):
        raise ValueError(f"omega_o={omega_o!r} is not allowed: a finite number > 0 (rad/s), or None for Table 3's")
    if isinstance(fps, bool) or not isinstance(fps, (int, np.integer)) or not 1 <= fps <= 120:
        raise ValueError(f"fps={fps!r} is not allowed: an integer frame rate in 1..120 (30 is the default)")
    if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) or not (
            math.isfinite(seconds) and seconds > 0):
        raise ValueError(f"seconds={seconds!r} is not allowed: a finite duration > 0 (s of simulated time)")
    if round(seconds * fps) < 1:
        raise ValueError(f"seconds={seconds!r} at fps={fps} gives no frame: at least 1 / fps s")
    check_time(f"seconds={seconds:g} at fps={fps} ({round(seconds * fps):,} frames)", round(seconds * fps),
               FRAME_SECONDS)
    given = size
    if isinstance(size, str):
        try:
            size = tuple(int(v) for v in size.lower().split("x"))
        except ValueError:
            raise ValueError(f"size={size!r} is not allowed: {_SIZE_CHOICES}") from None
    try:
        size = (int(size[0]), int(size[1])) if len(size) == 2 else None
    except (TypeError, ValueError):
        size = None
    if size not in SIZES:
        raise ValueError(f"size={given!r} is not allowed: (width, height) {_SIZE_CHOICES}")
    if camera not in CAMERAS:
        raise ValueError(f"camera={camera!r} is not allowed: one of {', '.join(CAMERAS)}")
    if isinstance(exaggerate, bool) or not isinstance(exaggerate, (int, float)) or not (
            math.isfinite(exaggerate) and 1 <= exaggerate <= 1e5):
        raise ValueError(f"exaggerate={exaggerate!r} is not allowed: a motion factor for the view in 1..1e5 "
                         "(1: true scale)")
    if quality not in QUALITIES:
        raise ValueError(f"quality={quality!r} is not allowed: one of {', '.join(QUALITIES)}")
    check_seed(seed)
    return float(omega_o), float(seconds), int(fps), size, float(exaggerate)


# ---------------------------------------------------------------------------------------------- frames


def iter_frames(observer: str = "reso", omega_o: float | None = None, seconds: float = 10.0, fps: int = 30,
                size=(640, 480), camera: str = "fixed", exaggerate: float = 1000.0, overrides: dict | None = None,
                seed: int = 0, quality: str = "medium", overlay: bool = True, stats: dict | None = None):
    """Run the replay loop and yield ``(t, frame)`` every ``1 / fps`` s of simulated time, ``round(seconds *
    fps)`` frames, the first at t = 0 (after reset). ``frame``: ``(height, width, 3)`` uint8 RGB. Arguments as
    :func:`render_video`; ``stats`` (a dict), if given, receives the running timings."""
    from .engine import S_E, MountEngine
    from .replay import Diverged, make_policy, noise_seed, replay_scenario

    omega_o, seconds, fps, (width, height), exaggerate = _check_args(observer, omega_o, seconds, fps, size, camera,
                                                                     exaggerate, quality, seed)
    n_frames = int(round(seconds * fps))
    scn = replay_scenario("mount", overrides)
    Ts = scn.mount.Ts
    steps_at = [int(round(i / (fps * Ts))) for i in range(n_frames)]
    eng = MountEngine([scn])
    eng.reset(seeds=[noise_seed(seed)])
    ctrl = make_policy(scn, observer, omega_o, scn.mount.torque_limit).rows
    data = eng.datas[0]

    views = ("fixed", "track") if camera == "both" else (camera,)
    vw = width // len(views)
    model = _view_model(eng.models[0], quality, vw, height)
    view = mujoco.MjData(model)
    az = azimuth_addresses(model)
    renderer = make_renderer(model, vw, height)
    _set_flags(renderer, quality)
    draw = _Overlay(width, height, views, exaggeration_label(exaggerate), observer, omega_o, fps) if overlay \
        else None
    st = stats if stats is not None else {}
    st.update(backend=os.environ.get("MUJOCO_GL"), frames=0, render_s=0.0, sim_s=0.0, overlay_s=0.0)
    frame = np.empty((height, width, 3), np.uint8)
    k, e = 0, 0.0  # the run starts at rest on the reference
    try:
        for target in steps_at:
            t0 = time.perf_counter()
            eng.run(ctrl, target - k)  # the replay's own loop, a frame's worth of control periods at a time
            k = target
            if eng.failure(0) is not None:
                raise Diverged(observer, omega_o, k * Ts, eng.failure(0))
            e = float(eng.S[0, S_E])
            t1 = time.perf_counter()
            exaggerated_view(model, view, data, az, exaggerate)
            for i, cam in enumerate(views):
                renderer.update_scene(view, camera=cam)
                frame[:, i * vw:(i + 1) * vw] = renderer.render()
            t2 = time.perf_counter()
            t = k * Ts
            img = draw(frame.copy(), t, float(data.qpos[az[0]]), e) if draw is not None else frame.copy()
            t3 = time.perf_counter()
            st["frames"] += 1
            st["sim_s"] += t1 - t0
            st["render_s"] += t2 - t1
            st["overlay_s"] += t3 - t2
            yield t, img
    finally:
        renderer.close()


def render_video(out, observer: str = "reso", omega_o: float | None = None, seconds: float = 10.0, fps: int = 30,
                 size=(640, 480), camera: str = "fixed", exaggerate: float = 1000.0, overrides: dict | None = None,
                 seed: int = 0, progress: bool = True, quality: str = "medium") -> dict:
    """Render ``seconds`` of the mount replay to an H.264 MP4 at ``out`` (``.mp4``), off-screen.

    * ``observer``, ``omega_o``: the ADR controller's observer (one of :data:`adrc_mj.OBSERVERS`) and its
      bandwidth (rad/s; None: Table 3's value for the observer);
    * ``seconds`` of simulated time, ``fps`` frames per second (30; the video plays in real time);
    * ``size``: ``(640, 480)`` or ``(1280, 720)`` (or ``"640x480"``, ``"1280x720"``);
    * ``camera``: ``"fixed"`` (the whole mount), ``"track"`` (follows the tube) or ``"both"`` side by side;
    * ``exaggerate``: factor on the azimuth joint angles in the *view only* (labelled on every frame);
    * ``overrides``: dotted scenario keys as ``adrc-mj --set`` (``{"friction_scale": 1.2}``); ``seed``: the env's;
    * ``progress``: a tqdm progress bar (on stderr); ``quality``: ``"low"``, ``"medium"`` or ``"high"``
      (:data:`QUALITIES`).

    Returns ``path``, ``frames``, ``seconds``, ``fps``, ``size``, ``camera``, ``observer``, ``omega_o``,
    ``exaggerate``, ``quality``, ``backend`` (the ``MUJOCO_GL`` used) and the mean costs per frame in ms:
    ``ms_per_frame`` (rendering: the view's ``mj_forward``, ``update_scene`` and ``render`` of every camera),
    ``ms_sim_per_frame`` (the env steps between two frames), ``ms_overlay_per_frame``, ``ms_encode_per_frame``,
    and ``wall_s``. Raises ValueError for a bad argument, :class:`adrc_mj.replay.Diverged` if the loop diverges
    (the frames so far are kept in the file: they show the divergence), OSError if the encoder's file does not
    hold every frame (a full disk).

    The MP4 is written to a hidden file beside ``out`` and renamed when complete: an interrupted or failed
    render (Ctrl-C, a full disk) never leaves a truncated video under the requested name.
    """
    import imageio.v2 as imageio
    from imageio_ffmpeg import count_frames_and_secs

    from .replay import Diverged

    path = Path(out)
    if path.suffix.lower() != ".mp4":
        raise ValueError(f"out={str(out)!r} is not allowed: an .mp4 path (H.264 MP4)")
    omega_o, seconds, fps, size, exaggerate = _check_args(observer, omega_o, seconds, fps, size, camera,
                                                          exaggerate, quality, seed)
    n_frames = int(round(seconds * fps))
    if path.parent and not path.parent.is_dir():
        raise ValueError(f"out={str(out)!r}: directory {str(path.parent)!r} does not exist")
    if path.exists() and not path.is_file():  # a folder, or a device such as a link to /dev/full
        raise ValueError(f"out={str(out)!r} is not allowed: it exists and is not a regular file")
    stats: dict = {}
    bar = None
    if progress:
        try:
            from tqdm.auto import tqdm

            bar = tqdm(total=n_frames, unit="frame", desc=f"rendering {path.name}", leave=False)
        except ImportError:  # tqdm missing: no bar
            bar = None
    frames = iter_frames(observer, omega_o, seconds, fps, size, camera, exaggerate, overrides, seed, quality,
                         stats=stats)
    wall0 = time.perf_counter()
    encode_s = 0.0
    part = path.with_name(f".{path.name}.part.mp4")  # same folder: the rename is atomic
    diverged = None
    try:
        writer = imageio.get_writer(str(part), format="FFMPEG", mode="I", fps=fps, codec="libx264", quality=7,
                                    pixelformat="yuv420p", macro_block_size=16, ffmpeg_log_level="error",
                                    output_params=["-preset", "veryfast", "-movflags", "+faststart"])
        try:
            for _, img in frames:
                t0 = time.perf_counter()
                writer.append_data(img)
                encode_s += time.perf_counter() - t0
                if bar is not None:
                    bar.update(1)
        except Diverged as err:
            diverged = err
        finally:
            frames.close()
            t0 = time.perf_counter()
            writer.close()
            encode_s += time.perf_counter() - t0
            if bar is not None:
                bar.close()
        # ffmpeg can exit 0 on a full disk, leaving a file that stops short or does not open at all
        try:
            written = count_frames_and_secs(str(part))[0]
        except RuntimeError:
            written = 0
        if written != stats.get("frames", 0):
            raise OSError(f"out={str(out)!r}: the encoder wrote {written} of {stats.get('frames', 0)} frames "
                          f"(is the disk full?); nothing was saved")
        os.replace(part, path)
    finally:
        part.unlink(missing_ok=True)
    if diverged is not None:
        raise diverged
    n = max(stats.get("frames", 0), 1)
    return {
        "path": str(path), "frames": stats.get("frames", 0), "seconds": stats.get("frames", 0) / fps, "fps": fps,
        "size": size, "camera": camera, "observer": observer, "omega_o": omega_o, "exaggerate": exaggerate,
        "quality": quality, "backend": stats.get("backend"),
        "ms_per_frame": stats["render_s"] / n * 1e3, "ms_sim_per_frame": stats["sim_s"] / n * 1e3,
        "ms_overlay_per_frame": stats["overlay_s"] / n * 1e3, "ms_encode_per_frame": encode_s / n * 1e3,
        "wall_s": time.perf_counter() - wall0,
    }


def render_still(out, t: float = 2.5, **kwargs) -> dict:
    """Save the frame at simulated time ``t`` (rounded to a frame) as an image (``.png``); ``kwargs`` as
    :func:`render_video` (not ``seconds``/``progress``). Returns ``path``, ``t``, ``size``, ``camera``."""
    from PIL import Image

    if isinstance(t, bool) or not isinstance(t, (int, float)) or not (math.isfinite(t) and t >= 0):
        raise ValueError(f"t={t!r} is not allowed: a time >= 0 (s)")
    fps = kwargs.get("fps", 30)
    seconds = (round(t * fps) + 1) / fps if isinstance(fps, int) and not isinstance(fps, bool) and fps > 0 else 1.0
    kwargs.pop("progress", None)
    last = None
    gen = iter_frames(seconds=seconds, **kwargs)  # iter_frames checks fps and the rest
    try:
        for tk, img in gen:
            last = (tk, img)
    finally:
        gen.close()
    Image.fromarray(last[1]).save(out)
    return {"path": str(out), "t": last[0], "size": (last[1].shape[1], last[1].shape[0]),
            "camera": kwargs.get("camera", "fixed")}

"""Off-screen video of the mount tracking the paper's reference: ``mujoco.Renderer`` frames, H.264 MP4.

The closed loop is the experiment replay's (:mod:`adrc_mj.mount.replay`): :meth:`adrc_mj.ADRCPolicy.for_scenario`
on :class:`adrc_mj.mount.engine.MountEngine`, one step per 1 ms control period. A frame is rendered every
``1 / fps`` s of *simulated* time (frame ``i`` shows the state after step ``round(i / (fps Ts))``), so the video
plays in real time. The look, the motion exaggeration (view only) and the overlay are :mod:`adrc_mj.mount.render`'s.

On the sky (``scenario="sky"``, a case by ``overrides={"reference.case": ...}``) both axes move under their own
controllers at true scale (no exaggeration by default), and a yellow arrow from the tube's centre points at the
target: where the tube should look.

**Render cost.** The default ``quality="medium"`` (512 px shadow map, no multisampling, no reflections, see
:data:`adrc_mj.mount.render.QUALITIES`) keeps a 640x480 frame under 50 ms on a 2-core CPU with Mesa llvmpipe;
``scripts/bench_render.py`` measures every size, camera layout and preset.

Example::

    from adrc_mj.front.video import render_video
    info = render_video("mount.mp4", observer="reso", seconds=10, size=(1280, 720), camera="both")
    print(info["ms_per_frame"])
"""
from __future__ import annotations

import math
import os
import time
from pathlib import Path

import mujoco
import numpy as np

from adrc_mj.core.validation import check_seed, check_time
from adrc_mj.mount.mjcf import model_for
from adrc_mj.mount.render import (QUALITIES, Overlay, azimuth_addresses, check_view, exaggerated_view,
                                  exaggeration_label, make_renderer, set_flags, view_model)

__all__ = ["SIZES", "CAMERAS", "iter_frames", "render_video", "render_still"]

#: Allowed frame sizes (width, height).
SIZES = ((640, 480), (1280, 720))
#: ``"fixed"``: the scene's fixed camera (whole mount); ``"track"``: the camera following the tube;
#: ``"both"``: the two side by side, each half the frame width.
CAMERAS = ("fixed", "track", "both")
_SIZE_CHOICES = " or ".join(f"{w}x{h}" for w, h in SIZES)
# Least time a frame takes (simulation and rendering; a GPU's EGL, where a 2-core CPU's Mesa takes 40-60 ms): a
# video whose frames would take longer than ADRC_MJ_MAX_SECONDS even at this speed is refused before it starts.
FRAME_SECONDS = 0.005


# ---------------------------------------------------------------------------------------------- arguments


def check_args(observer, omega_o, seconds, fps, size, camera, exaggerate, quality, seed):
    """The arguments of :func:`render_video`, checked: ``(omega_o, seconds, fps, size, exaggerate)``
    (``exaggerate`` None: 1000 on the paper's sine, its caller's choice on the sky)."""
    omega_o, fps, exaggerate = check_view(observer, omega_o, fps, 1000.0 if exaggerate is None else exaggerate)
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
    if quality not in QUALITIES:
        raise ValueError(f"quality={quality!r} is not allowed: one of {', '.join(QUALITIES)}")
    check_seed(seed)
    return float(omega_o), float(seconds), int(fps), size, float(exaggerate)


# ---------------------------------------------------------------------------------------------- frames


def iter_frames(observer: str = "reso", omega_o: float | None = None, seconds: float = 10.0, fps: int = 30,
                size=(640, 480), camera: str = "fixed", exaggerate: float | None = None, overrides: dict | None = None,
                seed: int = 0, quality: str = "medium", overlay: bool = True, stats: dict | None = None,
                scenario="mount", observer_el: str | None = None, omega_o_el: float | None = None):
    """Run the replay loop and yield ``(t, frame)`` every ``1 / fps`` s of simulated time, ``round(seconds *
    fps)`` frames, the first at t = 0 (after reset). ``frame``: ``(height, width, 3)`` uint8 RGB. Arguments as
    :func:`render_video`; ``stats`` (a dict), if given, receives the running timings."""
    from adrc_mj.mount.engine import MountEngine
    from adrc_mj.mount.layout import S_E, S_QD, S_QD_EL
    from adrc_mj.mount.policy import ADRCPolicy
    from adrc_mj.mount.replay import Diverged, noise_seed, replay_scenario

    scn = replay_scenario(scenario, overrides)
    if exaggerate is None and scn.both_axes:
        exaggerate = 1.0  # the sky's motion is seen at true scale
    omega_o, seconds, fps, (width, height), exaggerate = check_args(observer, omega_o, seconds, fps, size, camera,
                                                                     exaggerate, quality, seed)
    n_frames = int(round(seconds * fps))
    Ts = scn.mount.Ts
    steps_at = [int(round(i / (fps * Ts))) for i in range(n_frames)]
    eng = MountEngine([scn], model=model_for(scn.mount))  # a model with its geoms: the frames draw it
    eng.reset(seeds=[noise_seed(seed)])
    policies = [ADRCPolicy.for_scenario(scn, observer, omega_o)]
    if scn.both_axes:
        policies.append(ADRCPolicy.for_scenario(scn, observer_el or observer, omega_o if omega_o_el is None
                                                else omega_o_el, axis="el"))
    ctrl = ADRCPolicy.stack(policies).rows
    data = eng.datas[0]

    views = ("fixed", "track") if camera == "both" else (camera,)
    vw = width // len(views)
    model = view_model(eng.models[0], quality, vw, height)
    view = mujoco.MjData(model)
    az = azimuth_addresses(model)
    tube = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "tube")
    renderer = make_renderer(model, vw, height)
    set_flags(renderer, quality)
    draw = Overlay(width, height, views, exaggeration_label(exaggerate), observer, omega_o, fps) if overlay \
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
                if scn.both_axes:
                    target_arrow(renderer.scene, view.xpos[tube], eng.S[0, S_QD], eng.S[0, S_QD_EL])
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


def target_arrow(scene: mujoco.MjvScene, origin, az: float, zenith_distance: float, start: float = 0.7,
                 end: float = 1.5) -> None:
    """Add to ``scene`` a yellow arrow, ``start`` to ``end`` m from ``origin`` (the tube's centre: past its
    aperture), towards the direction at ``az`` (the azimuth motor's angle) and ``zenith_distance`` (the elevation
    motor's tilt from zenith): where a tube on its reference points."""
    if scene.ngeom >= scene.maxgeom:
        return
    s = math.sin(zenith_distance)
    direction = np.array([s * math.sin(az), -s * math.cos(az), math.cos(zenith_distance)])
    tail, tip = np.asarray(origin, float) + start * direction, np.asarray(origin, float) + end * direction
    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3), np.zeros(9),
                        np.array([1.0, 0.85, 0.1, 1.0], dtype=np.float32))
    mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_ARROW, 0.015, tail, tip)
    scene.ngeom += 1


def render_video(out, observer: str = "reso", omega_o: float | None = None, seconds: float = 10.0, fps: int = 30,
                 size=(640, 480), camera: str = "fixed", exaggerate: float | None = None, overrides: dict | None = None,
                 seed: int = 0, progress: bool = True, quality: str = "medium", scenario="mount",
                 observer_el: str | None = None, omega_o_el: float | None = None) -> dict:
    """Render ``seconds`` of the mount replay to an H.264 MP4 at ``out`` (``.mp4``), off-screen.

    * ``observer``, ``omega_o``: the ADR controller's observer (one of :data:`adrc_mj.OBSERVERS`) and its
      bandwidth (rad/s; None: Table 3's value for the observer);
    * ``seconds`` of simulated time, ``fps`` frames per second (30; the video plays in real time);
    * ``size``: ``(640, 480)`` or ``(1280, 720)`` (or ``"640x480"``, ``"1280x720"``);
    * ``camera``: ``"fixed"`` (the whole mount), ``"track"`` (follows the tube) or ``"both"`` side by side;
    * ``exaggerate``: factor on the azimuth joint angles in the *view only* (labelled on every frame; None: 1000,
      and 1 on the sky);
    * ``scenario``: ``"mount"`` (the paper's experiment), ``"mount-estimated"``, ``"sky"`` (both axes on a star
      track, a target arrow drawn) or a :class:`~adrc_mj.mount.scenario.MountScenario`; ``observer_el``,
      ``omega_o_el``: the elevation's observer on the sky (default: the azimuth's);
    * ``overrides``: dotted scenario keys as ``adrc-mj --set`` (``{"mount.friction_az.level": 1.2}``); ``seed``:
      the env's;
    * ``progress``: a tqdm progress bar (on stderr); ``quality``: ``"low"``, ``"medium"`` or ``"high"``
      (:data:`adrc_mj.mount.render.QUALITIES`).

    Returns ``path``, ``frames``, ``seconds``, ``fps``, ``size``, ``camera``, ``observer``, ``omega_o``,
    ``exaggerate``, ``quality``, ``backend`` (the ``MUJOCO_GL`` used) and the mean costs per frame in ms:
    ``ms_per_frame`` (rendering: the view's ``mj_forward``, ``update_scene`` and ``render`` of every camera),
    ``ms_sim_per_frame`` (the env steps between two frames), ``ms_overlay_per_frame``, ``ms_encode_per_frame``,
    and ``wall_s``. Raises ValueError for a bad argument, :class:`adrc_mj.mount.replay.Diverged` if the loop diverges
    (the frames so far are kept in the file: they show the divergence), OSError if the encoder's file does not
    hold every frame (a full disk).

    The MP4 is written to a hidden file beside ``out`` and renamed when complete: an interrupted or failed
    render (Ctrl-C, a full disk) never leaves a truncated video under the requested name.
    """
    import imageio.v2 as imageio
    from imageio_ffmpeg import count_frames_and_secs

    from adrc_mj.mount.replay import Diverged, replay_scenario

    path = Path(out)
    if path.suffix.lower() != ".mp4":
        raise ValueError(f"out={str(out)!r} is not allowed: an .mp4 path (H.264 MP4)")
    if exaggerate is None:
        exaggerate = 1.0 if replay_scenario(scenario, overrides).both_axes else 1000.0
    omega_o, seconds, fps, size, exaggerate = check_args(observer, omega_o, seconds, fps, size, camera,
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

            bar = tqdm(total=n_frames, unit="frame", desc=f"rendering {path.name}", leave=False, disable=None)
        except ImportError:  # tqdm missing: no bar
            bar = None
    frames = iter_frames(observer, omega_o, seconds, fps, size, camera, exaggerate, overrides, seed, quality,
                         stats=stats, scenario=scenario, observer_el=observer_el, omega_o_el=omega_o_el)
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

"""Render cost per video frame of the mount, at each size, camera layout and quality, next to the simulation cost.

    python scripts/bench_render.py [--frames 60] [--quality medium] [--all-qualities] [--json]

For each frame size (640x480, 1280x720) and camera layout (fixed, track, both) this runs the video loop of
``adrc_mj.front.video.iter_frames`` (the replay: ADRCPolicy with RESO driving the env, a frame every 1/30 s of simulated
time, azimuth motion x1000 in the view) and prints the mean cost per frame in ms of

  render   the view's mj_forward + mujoco.Renderer update_scene + render (both cameras for "both");
  sim      the 33-34 env steps (1 ms control periods) between two frames;
  overlay  the Pillow text panel and error chart;

and the frame rate those allow (render + sim + overlay; the H.264 encoding runs in an ffmpeg subprocess, in
parallel). The first frame (GL context creation) is not counted. ``MUJOCO_GL`` is set to ``egl`` when unset.
"""
from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402

from adrc_mj.front.video import CAMERAS, QUALITIES, SIZES, iter_frames  # noqa: E402


def gl_renderer() -> str:
    try:
        from OpenGL import GL

        return GL.glGetString(GL.GL_RENDERER).decode()
    except Exception:  # noqa: BLE001 (informational only)
        return "unknown"


def measure(size, camera, quality, frames: int) -> dict:
    stats: dict = {}
    gen = iter_frames(seconds=(frames + 1) / 30, fps=30, size=size, camera=camera, quality=quality, stats=stats)
    renderer = None
    base = None
    for i, _ in enumerate(gen):
        if i == 0:  # context creation and the first draw: not counted
            base = dict(stats)
            renderer = gl_renderer()
    n = stats["frames"] - base["frames"]
    ms = {k: (stats[f"{k}_s"] - base[f"{k}_s"]) / n * 1e3 for k in ("render", "sim", "overlay")}
    total = sum(ms.values())
    return {"size": f"{size[0]}x{size[1]}", "camera": camera, "quality": quality, "frames": n, **ms,
            "fps": 1e3 / total, "backend": stats["backend"], "gl_renderer": renderer}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=60, help="frames measured per case (default 60)")
    ap.add_argument("--quality", default="medium", choices=tuple(QUALITIES))
    ap.add_argument("--all-qualities", action="store_true", help="every quality preset, not only --quality")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    qualities = tuple(QUALITIES) if args.all_qualities else (args.quality,)
    rows = [measure(size, cam, q, args.frames) for q in qualities for size in SIZES for cam in CAMERAS]
    if args.json:
        print(json.dumps({"machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
                          "rows": rows}, indent=2))
        return
    print(f"MUJOCO_GL={rows[0]['backend']}, GL renderer: {rows[0]['gl_renderer']}, {os.cpu_count()} CPUs")
    print(f"{'size':>9} {'camera':>6} {'quality':>7} {'render ms':>10} {'sim ms':>7} {'overlay ms':>10} "
          f"{'frames/s':>9}")
    for r in rows:
        print(f"{r['size']:>9} {r['camera']:>6} {r['quality']:>7} {r['render']:10.1f} {r['sim']:7.2f} "
              f"{r['overlay']:10.2f} {r['fps']:9.1f}")


if __name__ == "__main__":
    main()

"""Off-screen video: a 1-second MP4 renders headless, with the right length, fps and size, and moving frames."""
import os
import signal
import subprocess
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")  # headless; before this module imports mujoco rendering

import numpy as np  # noqa: E402
import pytest  # noqa: E402

imageio = pytest.importorskip("imageio.v2")
pytest.importorskip("imageio_ffmpeg")

from adrc_mj.front.video import render_still, render_video  # noqa: E402


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    path = tmp_path_factory.mktemp("video") / "mount.mp4"
    info = render_video(path, observer="reso", seconds=1.0, fps=30, size=(640, 480), camera="fixed",
                        progress=False)
    reader = imageio.get_reader(str(path), format="FFMPEG")
    try:
        meta = reader.get_meta_data()
        frames = [np.asarray(f) for f in reader]
    finally:
        reader.close()
    return path, info, meta, frames


def test_one_second_video_has_30_frames_at_30_fps(video):
    path, info, meta, frames = video
    assert path.stat().st_size > 0
    assert info["frames"] == 30 and info["fps"] == 30 and info["seconds"] == pytest.approx(1.0)
    assert len(frames) == 30
    assert meta["fps"] == pytest.approx(30.0)
    assert meta.get("codec", "h264").startswith("h264")
    assert tuple(meta["size"]) == (640, 480)
    assert all(f.shape == (480, 640, 3) for f in frames)


def test_frames_change(video):
    _, _, _, frames = video
    first, last = frames[0].astype(int), frames[-1].astype(int)
    assert np.abs(first - last).mean() > 0.5  # overlay text and chart changed, the exaggerated fork turned
    h, w = first.shape[:2]
    mount = (slice(h // 3, h), slice(w // 4, 3 * w // 4))  # the mount itself, away from the text panel
    assert np.abs(first[mount] - last[mount]).max() > 60
    assert len({f.tobytes() for f in frames}) == len(frames)


def test_render_cost_is_reported(video):
    _, info, _, _ = video
    assert info["backend"] in ("egl", "osmesa", "glfw", "glx")
    for key in ("ms_per_frame", "ms_sim_per_frame", "ms_overlay_per_frame", "ms_encode_per_frame"):
        assert 0 < info[key] < 5000


def test_exaggeration_is_view_only(tmp_path):
    # the same frame time with and without exaggeration: same true numbers, different picture
    a = render_still(tmp_path / "a.png", t=1.0, exaggerate=1.0)
    b = render_still(tmp_path / "b.png", t=1.0, exaggerate=1000.0)
    assert a["t"] == b["t"]
    from PIL import Image

    ia, ib = (np.asarray(Image.open(p)).astype(int) for p in (a["path"], b["path"]))
    h, w = ia.shape[:2]
    assert np.abs(ia[h // 3:, w // 4:3 * w // 4] - ib[h // 3:, w // 4:3 * w // 4]).max() > 60


@pytest.mark.parametrize("kwargs, match", [
    (dict(size=(800, 600)), "size"),
    (dict(size="640x481"), "size"),
    (dict(size=(640,)), "size"),
    (dict(fps=0), "fps"),
    (dict(fps=29.97), "fps"),
    (dict(seconds=0), "seconds"),
    (dict(seconds=float("nan")), "seconds"),
    (dict(seconds=0.01), "no frame"),
    (dict(camera="side"), "camera"),
    (dict(exaggerate=0.5), "exaggerate"),
    (dict(exaggerate=float("inf")), "exaggerate"),
    (dict(observer="pid"), "observer"),
    (dict(omega_o=-80.0), "omega_o"),
    (dict(quality="ultra"), "quality"),
    (dict(size=(0, 480)), r"size=\(0, 480\) is not allowed: \(width, height\) 640x480 or 1280x720"),
    (dict(size=(-5, 480)), r"size=\(-5, 480\)"),
    (dict(size=(100000, 480)), r"size=\(100000, 480\)"),
    (dict(size="100000x100000"), "size='100000x100000'"),
    (dict(seconds=1e9), r"seconds=1e\+09 at fps=30 \(30,000,000,000 frames\) is not allowed: .*ADRC_MJ_MAX_SECONDS"),
    (dict(seed=1.5), "seed=1.5 is not allowed: it must be an integer >= 0"),
    (dict(seed=None), "seed=None"),
])
def test_bad_arguments_give_clear_errors(tmp_path, kwargs, match):
    out = tmp_path / "x.mp4"
    with pytest.raises(ValueError, match=match):
        render_video(out, progress=False, **kwargs)
    assert not out.exists()


def test_bad_output_path(tmp_path):
    with pytest.raises(ValueError, match="mp4"):
        render_video(tmp_path / "x.avi", seconds=1, progress=False)
    with pytest.raises(ValueError, match="does not exist"):
        render_video(tmp_path / "nowhere" / "x.mp4", seconds=1, progress=False)
    (tmp_path / "folder.mp4").mkdir()
    with pytest.raises(ValueError, match="folder.mp4' is not allowed: it exists and is not a regular file"):
        render_video(tmp_path / "folder.mp4", seconds=1, progress=False)


@pytest.mark.slow
def test_full_disk_is_an_error_and_leaves_no_file(tmp_path):
    small = tmp_path / "small"
    small.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(small)], capture_output=True)
    if mounted.returncode:
        pytest.skip(f"cannot mount a 64 kB tmpfs to fill (needs root): {mounted.stderr.decode().strip()}")
    try:
        with pytest.raises(OSError, match="wrote 0 of 60 frames"):
            render_video(small / "a.mp4", seconds=2, progress=False)
        assert os.listdir(small) == []
    finally:
        subprocess.run(["umount", str(small)], check=True)


@pytest.mark.slow
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_ctrl_c_or_sigterm_keeps_the_previous_video_and_leaves_no_partial_file(tmp_path, sig, code):
    out = tmp_path / "mount.mp4"
    out.write_bytes(b"the previous video")
    proc = subprocess.Popen([sys.executable, "-m", "adrc_mj.front.cli", "video", "--seconds", "60", "--out", str(out),
                             "--no-progress"], stderr=subprocess.PIPE)
    part = tmp_path / ".mount.mp4.part.mp4"
    deadline = time.monotonic() + 60
    while not (part.exists() and part.stat().st_size > 0) and time.monotonic() < deadline:
        time.sleep(0.1)  # until frames are being written
    proc.send_signal(sig)
    assert proc.wait(timeout=30) == code, proc.stderr.read().decode()
    assert out.read_bytes() == b"the previous video"
    assert os.listdir(tmp_path) == ["mount.mp4"]

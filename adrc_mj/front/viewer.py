"""``adrc-mj view``: the mount replay in a window, in real time (:class:`adrc_mj.mount.window.MountViewer`)."""
from __future__ import annotations

import time

from adrc_mj.front.video import CAMERAS, SIZES, check_args
from adrc_mj.mount.window import FPS, MountViewer

__all__ = ["view"]


def view(observer: str = "reso", omega_o: float | None = None, seconds: float | None = None,
         exaggerate: float = 1000.0, overrides: dict | None = None, seed: int = 0, fps: int = FPS) -> dict:
    """Replay the mount experiment's ADR controller with ``observer`` (bandwidth ``omega_o``, None: Table 3's)
    in a :class:`MountViewer`, in real time, for ``seconds`` of simulated time (None: the scenario's ``T``) or
    until the window is closed.

    The closed loop is the replay's: :meth:`adrc_mj.ADRCPolicy.for_env` on ``TelescopeMountEnv`` with
    ``overrides`` (dotted keys, as ``adrc-mj --set``; ``seconds`` sets ``T``) and the encoder noise of
    ``seed``, as :func:`adrc_mj.simulate` and ``adrc-mj video``. Returns the last step's info (``t``, ``e``,
    the costs so far, ...) with ``closed``, whether the window was closed before the end, and ``wall_s``, the
    wall-clock time from the first frame to the last step. Raises ValueError for a bad argument, RuntimeError
    without a display, :class:`adrc_mj.mount.replay.Diverged` if the loop diverges.
    """
    from adrc_mj.envs import TelescopeMountEnv
    from adrc_mj.mount.policy import ADRCPolicy
    from adrc_mj.mount.replay import Diverged

    # the video's checks (seconds: of simulated time; the size, camera and quality: placeholders)
    check_args(observer, omega_o, 1.0 if seconds is None else seconds, fps, SIZES[0], CAMERAS[0], exaggerate,
                "medium", seed)
    viewer = MountViewer(exaggerate, observer, omega_o, fps)
    ov = dict(overrides or {}) | ({"T": seconds} if seconds is not None else {})
    env = TelescopeMountEnv(overrides=ov, render_mode="human", viewer=viewer)
    try:
        policy = ADRCPolicy.for_env(env, observer, viewer.omega_o)
        obs, info = env.reset(seed=seed)  # the first frame, once the window is open
        wall0 = time.perf_counter()
        done = False
        while not (done or viewer.closed):
            obs, _, terminated, done, info = env.step(policy(obs))
            if terminated:
                raise Diverged(observer, viewer.omega_o, info["t"], env.engine.failure(0))
        return {**info, "closed": not done, "wall_s": time.perf_counter() - wall0}
    finally:
        env.close()

"""Render MJX env trajectories with ``mujoco.Renderer`` and save them as video / image strip.

MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` when ``mujoco`` is first imported, so
a process can't switch backends later. :func:`render_frames` therefore tries the current
process first and, if it has no working GL context, renders in a child process for each
backend of ``backends`` in turn (default: ``egl`` for GPUs, then ``osmesa`` for CPUs
(Debian/Ubuntu: ``apt-get install libosmesa6``), then ``glfw`` for desktops with a
display). If none works it raises a ``RuntimeError`` saying so.

Videos: mp4 through ``mediapy`` or ``imageio`` (with ffmpeg) when installed, else an
animated GIF through Pillow; :func:`save_strip` writes a PNG strip of a few frames.
"""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys
import tempfile
from collections.abc import Sequence

import mujoco
import numpy as np

from envs.mjx.assets import load_mj_model

GL_BACKENDS = ("egl", "osmesa", "glfw")
_GL_PLATFORM = {"egl": "egl", "osmesa": "osmesa"}  # PyOpenGL platform of each backend


def _render_here(
    mj_model: mujoco.MjModel, qpos: np.ndarray, height: int, width: int, camera: str | int
) -> np.ndarray:
    if (
        isinstance(camera, str)
        and mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0
    ):
        camera = -1  # the model has no camera of that name: free camera
    data = mujoco.MjData(mj_model)
    frames = []
    with mujoco.Renderer(mj_model, height=height, width=width) as renderer:
        for q in qpos:
            data.qpos[:] = q
            mujoco.mj_forward(mj_model, data)
            renderer.update_scene(data, camera=camera)
            frames.append(renderer.render().copy())
    return np.stack(frames)


def _render_in_child(
    backend: str, xml: str, qpos: np.ndarray, height: int, width: int, camera: str | int
) -> tuple[np.ndarray | None, str]:
    env = {**os.environ, "MUJOCO_GL": backend}
    env.pop("PYOPENGL_PLATFORM", None)
    if backend in _GL_PLATFORM:
        env["PYOPENGL_PLATFORM"] = _GL_PLATFORM[backend]
    root = str(pathlib.Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    with tempfile.TemporaryDirectory() as tmp:
        src, dst = os.path.join(tmp, "in.npz"), os.path.join(tmp, "out.npy")
        np.savez(src, qpos=qpos, xml=xml, height=height, width=width, camera=str(camera))
        cmd = [sys.executable, "-m", "envs.mjx.render", src, dst]
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
        if proc.returncode != 0 or not os.path.exists(dst):
            lines = (proc.stderr or proc.stdout).strip().splitlines()
            return None, lines[-1] if lines else f"exit code {proc.returncode}"
        return np.load(dst), ""


def render_frames(
    xml: str,
    qpos: np.ndarray,
    *,
    height: int = 240,
    width: int = 320,
    camera: str | int = "track",
    backends: Sequence[str] = GL_BACKENDS,
    in_process: bool = True,
) -> np.ndarray:
    """Images ``[T, height, width, 3]`` (uint8) of the poses ``qpos`` ``[T, nq]``.

    ``xml`` names the env's MJCF (``env.xml``, e.g. ``"ant.xml"``); ``camera`` is a camera
    name in the model (brax's models have a tracking camera ``"track"``) or an id (-1:
    free camera). See the module docstring for how the GL backend is chosen; with
    ``in_process=False`` only child processes are tried.
    """
    qpos = np.asarray(qpos, dtype=np.float64)
    mj_model = load_mj_model(xml)
    if qpos.ndim != 2 or qpos.shape[1] != mj_model.nq:
        raise ValueError(f"qpos must have shape [T, {mj_model.nq}] for {xml}, got {qpos.shape}")
    errors = []
    current = os.environ.get("MUJOCO_GL", "")
    if in_process:
        try:
            return _render_here(mj_model, qpos, height, width, camera)
        except Exception as e:  # noqa: BLE001 - any GL failure means: try another backend
            errors.append(f"in this process (MUJOCO_GL={current!r}): {type(e).__name__}: {e}")
    for backend in backends:
        if in_process and backend == current:
            continue
        frames, error = _render_in_child(backend, xml, qpos, height, width, camera)
        if frames is not None:
            return frames
        errors.append(f"MUJOCO_GL={backend}: {error}")
    raise RuntimeError(
        "No OpenGL backend could render (tried: "
        + "; ".join(errors)
        + "). On a GPU machine set MUJOCO_GL=egl; on a CPU machine install OSMesa "
        "(apt-get install libosmesa6) and set MUJOCO_GL=osmesa."
    )


def save_video(frames: np.ndarray, path: str | os.PathLike, fps: float = 30.0) -> pathlib.Path:
    """Write ``frames`` ``[T, H, W, 3]`` as mp4 (mediapy / imageio) or, failing that, GIF.

    Returns the path written (its suffix tells which format was used).
    """
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mp4 = path.with_suffix(".mp4")
    try:
        import mediapy

        mediapy.write_video(str(mp4), frames, fps=fps)
        return mp4
    except Exception:  # noqa: BLE001 - not installed or no ffmpeg: next writer
        pass
    try:
        import imageio.v2 as imageio

        imageio.mimwrite(str(mp4), list(frames), fps=fps)
        return mp4
    except Exception:  # noqa: BLE001
        pass
    from PIL import Image

    gif = path.with_suffix(".gif")
    images = [Image.fromarray(f) for f in frames]
    images[0].save(gif, save_all=True, append_images=images[1:], duration=1000 / fps, loop=0)
    return gif


def save_strip(frames: np.ndarray, path: str | os.PathLike, num: int = 6) -> pathlib.Path:
    """Write ``num`` evenly spaced frames side by side as one PNG."""
    from PIL import Image

    path = pathlib.Path(path).with_suffix(".png")
    path.parent.mkdir(parents=True, exist_ok=True)
    idx = np.linspace(0, len(frames) - 1, min(num, len(frames))).round().astype(int)
    Image.fromarray(np.concatenate([frames[i] for i in idx], axis=1)).save(path)
    return path


def _main(src: str, dst: str) -> None:
    """Child-process entry: render the request in ``src`` (npz) into ``dst`` (npy)."""
    req = np.load(src)
    camera = str(req["camera"])
    camera = int(camera) if camera.lstrip("-").isdigit() else camera
    mj_model = load_mj_model(str(req["xml"]))
    frames = _render_here(mj_model, req["qpos"], int(req["height"]), int(req["width"]), camera)
    np.save(dst, frames)


if __name__ == "__main__":
    _main(*sys.argv[1:3])

__all__ = ["GL_BACKENDS", "render_frames", "save_strip", "save_video"]

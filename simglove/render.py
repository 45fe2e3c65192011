"""Offscreen rendering to H.264 MP4 (``MUJOCO_GL=egl`` headless).

Shadows and reflections are off by default: on a CPU (llvmpipe) they cost several times the frame time.
Frames go to ffmpeg through imageio-ffmpeg as yuv420p, which every player and editor decodes.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from pathlib import Path
from types import TracebackType

import mujoco
import numpy as np
from numpy.typing import NDArray

from simglove.errors import RenderError


def make_renderer(
    model: mujoco.MjModel, width: int = 640, height: int = 480
) -> mujoco.Renderer:
    """A ``mujoco.Renderer``; grows the model's offscreen buffer when the frame needs it."""
    if width <= 0 or height <= 0:
        raise RenderError(f"frame size must be positive, got {width}x{height}")
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:  # GL context creation errors are plain Exceptions
        raise RenderError(
            f"cannot create an offscreen GL context ({exc}); set MUJOCO_GL=egl and install the "
            "EGL/Mesa libraries (libegl1, libgl1-mesa-dri), or MUJOCO_GL=osmesa"
        ) from exc


def render_rgb(
    renderer: mujoco.Renderer,
    data: mujoco.MjData,
    camera: int | str = -1,
    *,
    shadows: bool = False,
) -> NDArray[np.uint8]:
    """Render ``data``'s current state; returns ``(H, W, 3)`` uint8."""
    renderer.update_scene(data, camera=camera)
    flags = renderer.scene.flags
    flags[mujoco.mjtRndFlag.mjRND_SHADOW] = int(shadows)
    flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = int(shadows)
    return renderer.render()


#: The comment every video simglove renders carries (its MP4 metadata): how ``demo`` knows a video
#: beside its folder for one it may replace.
VIDEO_TAG = "rendered by simglove"


def is_simglove_video(path: Path) -> bool:
    """Whether the file ``path`` is a video simglove rendered (it carries :data:`VIDEO_TAG`)."""
    try:
        return VIDEO_TAG.encode() in path.read_bytes()
    except OSError:
        return False


class VideoWriter:
    """Write RGB frames to an H.264 (yuv420p) MP4. A context manager; the file is complete on exit.

    Args:
        path: output ``.mp4``; parent folders are created.
        fps: frames per second of the video.
    """

    def __init__(self, path: str | os.PathLike[str], fps: float = 30.0) -> None:
        if not np.isfinite(fps) or fps <= 0:
            raise RenderError(f"video fps must be positive, got {fps}")
        self.path = Path(path)
        self.fps = float(fps)
        self.n_frames = 0
        self._gen: Iterator[None] | None = None
        self._size: tuple[int, int] | None = None

    def __enter__(self) -> VideoWriter:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise RenderError(f"cannot write the video {self.path}: {err.strerror or err}") from None
        return self

    def write(self, frame: NDArray[np.uint8]) -> None:
        """Append one ``(H, W, 3)`` uint8 frame (H and W even, as yuv420p needs)."""
        import imageio_ffmpeg

        frame = np.ascontiguousarray(frame, dtype=np.uint8)
        if frame.ndim != 3 or frame.shape[2] != 3:
            raise RenderError(f"frames must be (H, W, 3) RGB, got {frame.shape}")
        h, w = frame.shape[:2]
        if self._gen is None:
            if h % 2 or w % 2:
                raise RenderError(f"frame size must be even for yuv420p, got {w}x{h}")
            self._size = (w, h)
            try:
                self._gen = imageio_ffmpeg.write_frames(
                    str(self.path), (w, h), fps=self.fps, codec="libx264", pix_fmt_out="yuv420p",
                    macro_block_size=1, quality=None,
                    output_params=["-crf", "20", "-preset", "veryfast", "-loglevel", "error",
                                   "-metadata", f"comment={VIDEO_TAG}"],
                )
                self._gen.send(None)
            except (OSError, RuntimeError) as err:
                self._gen = None
                raise RenderError(f"cannot write the video {self.path}: {err}") from None
        elif (w, h) != self._size:
            raise RenderError(f"frame size changed from {self._size} to {(w, h)}")
        try:
            self._gen.send(frame)
        except (OSError, RuntimeError) as err:  # ffmpeg exited: an unwritable path, a full disk
            self._gen = None
            first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise RenderError(f"cannot write the video {self.path}: ffmpeg stopped ({first})") from None
        self.n_frames += 1

    def close(self) -> None:
        if self._gen is not None:
            self._gen.close()
            self._gen = None

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
        if exc_type is None and self.n_frames == 0:
            raise RenderError(f"no frames were written to {self.path}")


def caption(frame: NDArray[np.uint8], lines: list[str], *, corner: str = "top-left") -> NDArray[np.uint8]:
    """Burn text lines into a copy of ``frame`` (white on a dark box), for labels and assist notes."""
    from PIL import Image, ImageDraw

    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img)
    text = "\n".join(lines)
    box = draw.multiline_textbbox((0, 0), text)
    w, h = box[2] - box[0] + 12, box[3] - box[1] + 10
    x = 6 if "left" in corner else frame.shape[1] - w - 6
    y = 6 if "top" in corner else frame.shape[0] - h - 6
    draw.rectangle((x, y, x + w, y + h), fill=(20, 20, 20))
    draw.multiline_text((x + 6, y + 4), text, fill=(255, 255, 255))
    return np.asarray(img)


def read_video(path: str | os.PathLike[str]) -> tuple[NDArray[np.uint8], float]:
    """Decode an MP4 back to ``(N, H, W, 3)`` uint8 frames and its fps (for tests and reports)."""
    import imageio_ffmpeg

    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    w, h = meta["size"]
    frames = [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in gen]
    if not frames:
        raise RenderError(f"{path} holds no frames")
    return np.stack(frames), float(meta["fps"])


def render_sequence(
    model: mujoco.MjModel,
    n_frames: int,
    set_state: Callable[[mujoco.MjData, int], list[str] | None],
    path: str | os.PathLike[str],
    *,
    fps: float = 30.0,
    width: int = 640,
    height: int = 480,
    camera: int | str = -1,
    shadows: bool = False,
    progress: bool = True,
    desc: str = "render",
) -> int:
    """Render ``n_frames`` frames; ``set_state(data, i)`` poses ``data`` (and may return caption lines).

    Returns the number of frames written.
    """
    from tqdm import tqdm

    data = mujoco.MjData(model)
    renderer = make_renderer(model, width, height)
    try:
        with VideoWriter(path, fps) as vw:
            for i in tqdm(range(n_frames), desc=desc, unit="frame", disable=not progress, leave=False):
                lines = set_state(data, i)
                mujoco.mj_forward(model, data)
                frame = render_rgb(renderer, data, camera, shadows=shadows)
                vw.write(caption(frame, lines) if lines else frame)
            return vw.n_frames
    finally:
        renderer.close()

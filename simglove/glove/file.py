"""Replay a saved take as a :class:`~simglove.glove.source.GloveSource`."""

from __future__ import annotations

import os
import time
from pathlib import Path

from simglove.glove.source import GloveFrame, GloveSource
from simglove.glove.take import GloveTake, load_take, take_frames


class FileSource(GloveSource):
    """Frames of a take (``.npz``) or of an in-memory :class:`GloveTake`.

    Args:
        take: a path to a ``.npz`` take or a take.
        realtime: pace frames by their timestamps (for live previews); default as fast as read.
        loop: start over at the end (``t`` keeps increasing by the take's duration + one frame).
    """

    def __init__(
        self,
        take: str | os.PathLike[str] | GloveTake,
        *,
        realtime: bool = False,
        loop: bool = False,
    ) -> None:
        self.take = take if isinstance(take, GloveTake) else load_take(Path(take))
        self.rate_hz = self.take.rate_hz
        self.device = self.take.device
        self.calibration = self.take.calibration
        self.source_info = f"replay of {take}" if not isinstance(take, GloveTake) else "replay"
        self.realtime = realtime
        self.loop = loop
        self._frames = take_frames(self.take)
        self._i = 0
        self._offset = 0.0
        self._start: float | None = None

    def open(self) -> None:
        self._i = 0
        self._offset = 0.0
        self._start = time.monotonic()

    @property
    def ended(self) -> bool:
        return not self.loop and self._i >= len(self._frames)

    def read(self, timeout: float | None = None) -> GloveFrame | None:
        if self._i >= len(self._frames):
            if not self.loop:
                return None
            self._i = 0
            self._offset += self.take.duration + 1.0 / self.rate_hz
        f = self._frames[self._i]
        t = f.t - float(self.take.t[0]) + self._offset
        if self.realtime:
            if self._start is None:
                self._start = time.monotonic()
            wait = self._start + t - time.monotonic()
            if timeout is not None and wait > timeout:
                time.sleep(max(0.0, timeout))
                return None
            if wait > 0.0:
                time.sleep(wait)
        self._i += 1
        if t == f.t:
            return f
        return GloveFrame(t, f.flex_raw, f.flex, f.wrist_pos, f.wrist_quat, f.tracked, f.buttons)

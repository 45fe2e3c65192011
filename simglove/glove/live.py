"""Live glove sources: a reader thread feeding a bounded queue (see :class:`LiveSource`)."""

from __future__ import annotations

import threading
import time
from abc import abstractmethod
from collections import deque
from collections.abc import Callable

from simglove.errors import DeviceError, GloveError
from simglove.glove.source import GloveFrame, GloveSource, SourceStatus


class LiveSource(GloveSource):
    """A source fed by a reader thread through a bounded queue.

    Subclasses implement :meth:`_connect`, :meth:`_disconnect` and :meth:`_produce`. When the queue
    is full the *oldest* frame is dropped and counted in :attr:`n_dropped` (the consumer fell behind
    by ``queue_size`` frames; the HID buffer would otherwise go stale). A
    :class:`~simglove.errors.DeviceError` raised by ``_produce`` either ends the stream (delivered
    to the consumer after every earlier frame) or, with ``reconnect=True``, is reported as a
    :class:`SourceStatus` while the thread retries ``_connect`` every ``retry_s`` seconds.
    """

    def __init__(
        self,
        *,
        queue_size: int = 4096,
        reconnect: bool = False,
        retry_s: float = 0.5,
        on_status: Callable[[SourceStatus], None] | None = None,
    ) -> None:
        if queue_size < 1:
            raise GloveError(f"queue_size must be >= 1, got {queue_size}")
        self.reconnect = reconnect
        self.retry_s = float(retry_s)
        self.on_status = on_status
        self.n_dropped = 0
        self.status_log: list[SourceStatus] = []
        self.connected = False
        self._maxsize = int(queue_size)
        self._items: deque[object] = deque()
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._ended = False
        self._t0: float | None = None
        self._last_t = -1.0

    # -- subclass hooks -------------------------------------------------------------------------
    @abstractmethod
    def _connect(self) -> None:
        """Open the device; raise :class:`DeviceError` if it is not there."""

    @abstractmethod
    def _disconnect(self) -> None:
        """Close the device; must not raise."""

    @abstractmethod
    def _produce(self) -> GloveFrame | None:
        """Block at most ~0.1 s for one frame; ``None`` if none; raise DeviceError on failure."""

    # -- helpers for subclasses -----------------------------------------------------------------
    def _now(self) -> float:
        """Seconds since the first frame, strictly increasing across calls (monotonic clock)."""
        now = time.monotonic()
        if self._t0 is None:
            self._t0 = now
        t = now - self._t0
        if t <= self._last_t:
            t = self._last_t + 1e-6
        self._last_t = t
        return t

    # -- GloveSource ----------------------------------------------------------------------------
    def open(self) -> None:
        if self._thread is not None:
            return
        self._connect()  # in the caller's thread, so "device not found" surfaces here
        self.connected = True
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"{type(self).__name__}-reader")
        self._thread.daemon = True
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self.connected:
            self._disconnect()
            self.connected = False
        self._finish()

    @property
    def ended(self) -> bool:
        with self._cond:
            return self._ended and not self._items

    def read(self, timeout: float | None = None) -> GloveFrame | None:
        if self._thread is None and not self._ended:
            raise GloveError(f"{type(self).__name__} is not open; use it as a context manager")
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            with self._cond:
                while not self._items:
                    if self._ended:
                        return None
                    wait = 0.1 if deadline is None else deadline - time.monotonic()
                    if wait <= 0.0:
                        return None
                    self._cond.wait(min(wait, 0.1))
                item = self._items.popleft()
            if isinstance(item, GloveFrame):
                return item
            if isinstance(item, SourceStatus):
                self.status_log.append(item)
                if self.on_status is not None:
                    self.on_status(item)
                continue
            if isinstance(item, BaseException):
                with self._cond:
                    self._ended = True
                raise item

    def _put(self, item: object) -> None:
        """Append ``item``; a full queue drops its oldest *frame* (events and errors are kept)."""
        with self._cond:
            if len(self._items) >= self._maxsize:
                for i, old in enumerate(self._items):
                    if isinstance(old, GloveFrame):
                        del self._items[i]
                        self.n_dropped += 1
                        break
            self._items.append(item)
            self._cond.notify_all()

    def _finish(self) -> None:
        with self._cond:
            self._ended = True
            self._cond.notify_all()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                frame = self._produce()
            except DeviceError as err:
                self._disconnect()
                self.connected = False
                if not self.reconnect:
                    self._put(err)
                    self._finish()
                    return
                self._put(SourceStatus("disconnected", str(err), time.monotonic()))
                if not self._reconnect_loop():
                    self._finish()
                    return
                continue
            except Exception as err:  # a bug or an unexpected library error: hand it over
                self._put(DeviceError(f"{type(self).__name__} reader failed: {err!r}"))
                self._finish()
                return
            if frame is not None:
                self._put(frame)

    def _reconnect_loop(self) -> bool:
        while not self._stop.wait(self.retry_s):
            try:
                self._connect()
            except DeviceError:
                continue
            self.connected = True
            self._put(SourceStatus("reconnected", f"{self.device} is back", time.monotonic()))
            return True
        return False

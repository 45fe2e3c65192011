"""Live glove sources: a reader thread feeding a bounded queue (see :class:`LiveSource`)."""

from __future__ import annotations

import contextlib
import math
import threading
import time
from abc import abstractmethod
from collections import deque
from collections.abc import Callable

from simglove.errors import DeviceError, GloveError
from simglove.glove.source import GloveFrame, GloveSource, SourceStatus

#: Seconds :meth:`LiveSource.close` waits for the reader thread to stop (default).
CLOSE_TIMEOUT_S = 5.0


class LiveSource(GloveSource):
    """A source fed by a reader thread through a bounded queue.

    Subclasses implement :meth:`_connect`, :meth:`_disconnect` and :meth:`_produce`. When the queue
    is full the *oldest* frame is dropped and counted in :attr:`n_dropped` (the consumer fell behind
    by ``queue_size`` frames; the HID buffer would otherwise go stale). A
    :class:`~simglove.errors.DeviceError` raised by ``_produce`` either ends the stream (delivered
    to the consumer after every earlier frame) or, with ``reconnect=True``, is reported as a
    :class:`SourceStatus` while the thread retries ``_connect`` every ``retry_s`` seconds.

    **The reader thread owns the device.** :meth:`open` connects in the caller's thread (so "not
    found" surfaces there) and then hands the device to the thread; from then on only the thread
    calls ``_produce``, ``_connect`` and ``_disconnect`` (hidapi forbids concurrent calls on one
    device). :meth:`close` sets a flag and waits up to ``close_timeout_s``; the thread disconnects
    itself when it sees the flag. If it is stuck in a device call for longer, :meth:`close` reports
    a ``"warning"`` status and returns, :attr:`still_closing` is True; the thread still disconnects
    when the call returns, and :meth:`open` refuses to start a new session until it has.

    **Stalls.** With ``stall_s`` set, ``stall_s`` seconds without a frame (the device is connected
    but silent) are reported once as a ``"stalled"`` status, and the next frame is preceded by a
    ``"resumed"`` status; the stream goes on. Status kinds: ``"disconnected"``, ``"reconnected"``,
    ``"stalled"``, ``"resumed"``, ``"warning"``.

    A closed source can be opened again: each :meth:`open` starts a new session (empty queue, time
    from 0, counters reset).
    """

    def __init__(
        self,
        *,
        queue_size: int = 4096,
        reconnect: bool = False,
        retry_s: float = 0.5,
        on_status: Callable[[SourceStatus], None] | None = None,
        stall_s: float | None = None,
        close_timeout_s: float = CLOSE_TIMEOUT_S,
    ) -> None:
        if queue_size < 1:
            raise GloveError(f"queue_size must be >= 1, got {queue_size}")
        if stall_s is not None and not (math.isfinite(stall_s) and stall_s > 0):
            raise GloveError(f"stall_s must be a positive number of seconds or None (off), got {stall_s}")
        if not (math.isfinite(close_timeout_s) and close_timeout_s > 0):
            raise GloveError(f"close_timeout_s must be a positive number of seconds, got {close_timeout_s}")
        self.reconnect = reconnect
        self.retry_s = float(retry_s)
        self.on_status = on_status
        self.stall_s = None if stall_s is None else float(stall_s)
        self.close_timeout_s = float(close_timeout_s)
        self.n_dropped = 0
        self.status_log: list[SourceStatus] = []
        self.connected = False
        self._maxsize = int(queue_size)
        self._items: deque[object] = deque()
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._is_open = False
        self._ended = False
        self._t0: float | None = None
        self._last_t = -1.0

    # -- subclass hooks -------------------------------------------------------------------------
    @abstractmethod
    def _connect(self) -> None:
        """Open the device; raise :class:`DeviceError` if it is not there."""

    @abstractmethod
    def _disconnect(self) -> None:
        """Close the device for good (end of the session: restore its settings); must not raise."""

    @abstractmethod
    def _produce(self) -> GloveFrame | None:
        """Block at most ~0.1 s for one frame; ``None`` if none; raise DeviceError on failure."""

    def _release_after_error(self) -> None:
        """Close a failed device before reconnecting (default: :meth:`_disconnect`); must not raise."""
        self._disconnect()

    def _begin_session(self) -> None:
        """Reset per-session state of a subclass; called by :meth:`open` before :meth:`_connect`."""

    def _stall_message(self, silent_s: float) -> str:
        """Text of the ``"stalled"`` status after ``silent_s`` seconds without a frame."""
        return f"no frames from {self.device} for {silent_s:.1f} s; still listening"

    def _resume_message(self, silent_s: float) -> str:
        """Text of the ``"resumed"`` status after a stall of ``silent_s`` seconds."""
        return f"frames from {self.device} again after {silent_s:.1f} s"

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

    def _status(self, kind: str, message: str) -> None:
        """Queue a :class:`SourceStatus` (delivered to ``on_status`` in stream order by :meth:`read`)."""
        self._put(SourceStatus(kind, message, time.monotonic()))

    @property
    def stopping(self) -> bool:
        """Whether :meth:`close` asked the reader to stop (long device calls may check it)."""
        return self._stop.is_set()

    # -- GloveSource ----------------------------------------------------------------------------
    def open(self) -> None:
        """Connect and start the reader (a new session). Idempotent while open.

        Raises :class:`DeviceError` if the device is not there, or if a previous session's reader
        is still stuck in a device call (see :meth:`close`).
        """
        if self._is_open:
            return
        old = self._thread
        if old is not None:
            old.join(timeout=self.close_timeout_s)
            if old.is_alive():
                raise DeviceError(
                    f"cannot open {self.device} again: the previous session's reader is still stuck "
                    f"in a device call after {self.close_timeout_s:.1f} s; try again later or replug it"
                )
        self._thread = None
        with self._cond:
            self._items.clear()
            self._ended = False
        self._stop.clear()
        self._t0, self._last_t = None, -1.0
        self.n_dropped = 0
        self.status_log = []
        self._begin_session()
        self._connect()  # in the caller's thread, so "device not found" surfaces here
        self.connected = True
        self._is_open = True
        self._thread = threading.Thread(target=self._run, name=f"{type(self).__name__}-reader")
        self._thread.daemon = True
        self._thread.start()

    @property
    def still_closing(self) -> bool:
        """True after :meth:`close` while the reader is still stuck in a device call (it closes the
        device when the call returns); False once the device is closed."""
        th = self._thread
        return not self._is_open and th is not None and th.is_alive()

    def close(self) -> None:
        """Stop the reader, which disconnects the device itself; wait up to ``close_timeout_s``.
        Idempotent. If the reader is stuck in a device call for longer, a ``"warning"`` status says
        so and :attr:`still_closing` stays True until the thread has closed the device. Frames still
        queued stay readable.
        """
        self._stop.set()
        th = self._thread
        if th is not None and th is not threading.current_thread():
            th.join(timeout=self.close_timeout_s)
            if th.is_alive():
                if self._is_open:
                    self._deliver(SourceStatus(
                        "warning",
                        f"{self.device}: the reader did not stop within {self.close_timeout_s:.1f} s (a "
                        "device call is hanging); it closes the device when that call returns",
                        time.monotonic(),
                    ))
            else:
                self._thread = None
        self._is_open = False
        self._finish()

    @property
    def ended(self) -> bool:
        with self._cond:
            return self._ended and not self._items

    def read(self, timeout: float | None = None) -> GloveFrame | None:
        if not self._is_open and not self._ended:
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
                self._deliver(item)
                continue
            if isinstance(item, BaseException):
                with self._cond:
                    self._ended = True
                raise item

    def _deliver(self, st: SourceStatus) -> None:
        self.status_log.append(st)
        if self.on_status is not None:
            self.on_status(st)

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

    # -- the reader thread ----------------------------------------------------------------------
    def _run(self) -> None:
        try:
            self._loop()
        except Exception as err:  # a bug or an unexpected library error: hand it over
            self._put(DeviceError(f"{type(self).__name__} reader failed: {err!r}"))
        finally:
            if self.connected:  # stopped (or failed) while connected: the thread closes its device
                with contextlib.suppress(Exception):
                    self._disconnect()
                self.connected = False
            self._finish()

    def _loop(self) -> None:
        last = time.monotonic()
        stalled = False
        while not self._stop.is_set():
            try:
                frame = self._produce()
            except DeviceError as err:
                self.connected = False
                if not self.reconnect:
                    self._disconnect()
                    self._put(err)
                    return
                self._release_after_error()
                self._status("disconnected", str(err))
                if not self._reconnect_loop():
                    return
                last, stalled = time.monotonic(), False
                continue
            now = time.monotonic()
            if frame is not None:
                if stalled:
                    self._status("resumed", self._resume_message(now - last))
                    stalled = False
                last = now
                self._put(frame)
            elif self.stall_s is not None and not stalled and now - last >= self.stall_s:
                stalled = True
                self._status("stalled", self._stall_message(now - last))

    def _reconnect_loop(self) -> bool:
        while not self._stop.wait(self.retry_s):
            try:
                self._connect()
            except DeviceError:
                continue
            self.connected = True
            if self._stop.is_set():
                return False  # _run's cleanup disconnects
            self._status("reconnected", f"{self.device} is back")
            return True
        return False

"""Whole P5 input reports from hidapi reads (:class:`ReportAssembler`): hidapi's libusb backend returns
one USB packet per read, so an interrupt endpoint whose packets are shorter than a report delivers each
report in pieces (``docs/glove.md``)."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence

from simglove.glove.p5_codec import REPORT_LEN

#: Input report IDs the data interface declares (protocol notes section 1); only 1 is decoded.
INPUT_REPORT_IDS = frozenset({1, 3, 8})


class ReportAssembler:
    """Whole input reports from hidapi reads, which may each hold only a piece (USB packet) of one.

    A read of exactly ``report_len`` bytes is a whole report. A shorter read is a *fragment*:

    - a report starts with a fragment whose byte 0 is a known input report ID (:data:`INPUT_REPORT_IDS`);
      a fragment that arrives while no report is started and does not begin so is skipped;
    - the pieces of one report all have the length of its first piece except the last, which may be
      shorter, and they add up to exactly ``report_len`` bytes;
    - a report made of pieces is passed on only once it is *confirmed*: the next read begins with a
      report ID (the next report starts where this one ended), or reads time out (the glove fell
      silent), or the device fails. Otherwise the pieces did not line up (a packet was lost, or the
      stream was joined mid-report): the report is dropped, and the assembly restarts at the first of
      its later pieces that begins with a report ID (resynchronisation).

    A lost piece therefore makes the pieces around it misfit and is caught, unless the loss is a
    whole number of reports' worth of pieces (then the stitched pieces line up) or a misplaced piece
    happens to begin with a report ID and so does the read after it. The realistic cause of such a
    loss, hidapi's libusb backend dropping its oldest queued packets while nobody reads, is caught by
    the driver instead (:data:`READ_GAP_S`: a report half-read before a gap in reading is dropped).
    Each passed-on report carries the time its last piece arrived (``clock()`` then); confirmation
    delays it by one report period. Reads longer than a report are skipped. Everything skipped is
    counted.

    Attributes:
        n_whole: whole-report reads. n_assembled: reports put together from pieces.
        n_bad_length: reads longer than a report. n_bad_fragments: pieces skipped.
        n_resyncs: assemblies that did not line up.
    """

    def __init__(self, report_len: int = REPORT_LEN, ids: frozenset[int] = INPUT_REPORT_IDS) -> None:
        self.report_len = int(report_len)
        self.ids = ids
        self.n_whole = 0
        self.n_assembled = 0
        self.n_bad_length = 0
        self.n_bad_fragments = 0
        self.n_resyncs = 0
        self.last_bad_length = 0
        self._pending: list[bytes] = []
        self._t_done = 0.0

    @property
    def n_skipped(self) -> int:
        """Reads skipped: too long, or pieces that formed no report."""
        return self.n_bad_length + self.n_bad_fragments

    @property
    def partial(self) -> bool:
        """Whether pieces of a report are held (complete or not)."""
        return bool(self._pending)

    @property
    def complete(self) -> bool:
        """Whether the held pieces make a whole report (awaiting confirmation)."""
        return self._complete()

    def _size(self) -> int:
        return sum(len(p) for p in self._pending)

    def _complete(self) -> bool:
        return bool(self._pending) and self._size() == self.report_len

    def _emit(self, out: list[tuple[bytes, float]]) -> None:
        out.append((b"".join(self._pending), self._t_done))
        self.n_assembled += 1
        self._pending = []

    def feed(
        self, data: bytes | bytearray | Sequence[int], clock: Callable[[], float]
    ) -> list[tuple[bytes, float]]:
        """One non-empty read; returns the confirmed reports ``(bytes, t)``, oldest first."""
        data = bytes(data)
        out: list[tuple[bytes, float]] = []
        if not data:
            return self.idle()
        if len(data) >= self.report_len:
            if self._pending:  # a read that is not a piece ends any assembly
                if self._complete() and data[0] in self.ids:
                    self._emit(out)
                else:
                    self._drop_pending()
            if len(data) == self.report_len:
                self.n_whole += 1
                out.append((data, clock()))
            else:
                self.n_bad_length += 1
                self.last_bad_length = len(data)
            return out
        work = deque([data])
        while work:
            frag = work.popleft()
            if self._complete():
                if frag[0] in self.ids:
                    self._emit(out)
                else:  # the next piece does not begin a report: this one did not line up
                    self._resync([*self._pending[1:], frag], work)
                    continue
            if not self._pending:
                if frag[0] in self.ids:
                    self._pending = [frag]
                else:
                    self.n_bad_fragments += 1
                continue
            first, last = len(self._pending[0]), len(self._pending[-1])
            if last != first or len(frag) > first or self._size() + len(frag) > self.report_len:
                self._resync([*self._pending[1:], frag], work)
                continue
            self._pending.append(frag)
            if self._size() == self.report_len:
                self._t_done = clock()
        return out

    def _resync(self, later: list[bytes], work: deque[bytes]) -> None:
        """Drop the current assembly; restart at the first of ``later`` that begins with a report ID."""
        self.n_resyncs += 1
        self.n_bad_fragments += 1  # the assembly's first piece
        self._pending = []
        for i, frag in enumerate(later):
            if frag[0] in self.ids:
                work.extendleft(reversed(later[i:]))
                return
            self.n_bad_fragments += 1

    def _drop_pending(self) -> None:
        if self._pending:
            self.n_bad_fragments += len(self._pending)
            self.n_resyncs += 1
            self._pending = []

    def idle(self) -> list[tuple[bytes, float]]:
        """A read timed out (or the device failed): a complete report is confirmed, a partial one dropped."""
        out: list[tuple[bytes, float]] = []
        if self._complete():
            self._emit(out)
        else:
            self._drop_pending()
        return out

    def reset(self) -> None:
        """The device was reopened: drop any partial report (counted)."""
        self._drop_pending()

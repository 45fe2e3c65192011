"""The ``udp:PORT`` source on loopback: valid, malformed and out-of-order datagrams."""

from __future__ import annotations

import json
import socket
import threading
import time

import numpy as np
import pytest

from simglove.errors import DeviceNotFoundError, GloveError
from simglove.glove.source import GloveFrame, open_source
from simglove.glove.udp import DatagramError, UdpSource, parse_datagram, send_frame

MALFORMED = [
    b"not json",
    b"\xff\xfe",
    b"[1, 2, 3]",
    json.dumps({"flex": [0.1] * 5}).encode(),
    json.dumps({"t": "soon", "flex": [0.1] * 5}).encode(),
    json.dumps({"t": 1.0, "flex": [0.1] * 4}).encode(),
    json.dumps({"t": 1.0, "flex": [0.1, 0.2, 0.3, 0.4, 1.5]}).encode(),
    b'{"t": 1.0, "flex": [0.1, 0.2, 0.3, 0.4, NaN]}',
    json.dumps({"t": 1.0, "flex": [0.1] * 5, "wrist_pos": [0, 0, 0]}).encode(),
    json.dumps({"t": 1.0, "flex": [0.1] * 5, "wrist_pos": [0, 0, 0],
                "wrist_quat": [2, 0, 0, 0]}).encode(),
    json.dumps({"t": 1.0, "flex": [0.1] * 5, "buttons": -1}).encode(),
    json.dumps({"t": 1.0, "flex": [0.1] * 5, "tracked": True}).encode(),
]


def collect(src: UdpSource, n: int, limit_s: float = 3.0) -> list[GloveFrame]:
    frames: list[GloveFrame] = []
    end = time.monotonic() + limit_s
    while len(frames) < n and time.monotonic() < end:
        f = src.read(timeout=0.05)
        if f is not None:
            frames.append(f)
    return frames


def test_parse_datagram_rejects_each_malformed_kind() -> None:
    for data in MALFORMED:
        with pytest.raises(DatagramError):
            parse_datagram(data)
    ok = parse_datagram(b'{"t": 2, "flex": [0, 0.5, 1, 0, 0], "wrist_pos": [0.1, 0, 0], '
                        b'"wrist_quat": [0, 0, 0, 1.0001]}')
    assert ok["tracked"] and ok["wrist_quat"] == pytest.approx([0, 0, 0, 1])


def test_loopback_with_malformed_and_out_of_order() -> None:
    src = UdpSource(0)
    with src:
        addr = src.address
        assert addr[0] == "127.0.0.1" and addr[1] > 0
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

        def sender() -> None:
            for i in range(50):
                t = 100.0 + i * 0.01
                pose = ([0.01 * i, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]) if i % 3 else (None, None)
                send_frame(sock, addr, t, [i / 49.0] * 5, *pose, buttons=i % 4)
                if i % 10 == 5:
                    sock.sendto(MALFORMED[i // 10], addr)
                    send_frame(sock, addr, t - 0.005, [0.0] * 5)  # late: out of order
                    send_frame(sock, addr, t, [0.0] * 5)  # duplicate time
                time.sleep(0.001)

        th = threading.Thread(target=sender)
        th.start()
        frames = collect(src, 50)
        th.join()
        time.sleep(0.05)
        sock.close()
    assert len(frames) == 50
    t = np.array([f.t for f in frames])
    np.testing.assert_allclose(t, np.arange(50) * 0.01, atol=1e-9)
    assert src.n_malformed == 5 and src.n_out_of_order == 10 and src.n_received == 65
    assert frames[10].flex == pytest.approx([10 / 49.0] * 5)
    assert frames[10].flex_raw.tolist() == [round(1000 * 10 / 49.0)] * 5
    assert [f.tracked for f in frames[:4]] == [False, True, True, False]
    np.testing.assert_array_equal(frames[3].wrist_pos, frames[2].wrist_pos)  # held
    assert frames[7].buttons == 3
    assert src.device == f"udp:{addr[1]}"


def test_open_source_spec_and_busy_port() -> None:
    a = open_source("udp:0")
    assert isinstance(a, UdpSource)
    with a, pytest.raises(DeviceNotFoundError, match="cannot listen"):
        UdpSource(a.port).open()
    with pytest.raises(GloveError, match="port number"):
        open_source("udp:abc")


def test_reader_never_blocks_consumer() -> None:
    with UdpSource(0) as src:
        t0 = time.monotonic()
        assert src.read(timeout=0.05) is None
        assert time.monotonic() - t0 < 0.5


def test_datagrams_that_break_the_parser_are_malformed_not_fatal() -> None:
    """An integer too large for a float (OverflowError in math.isfinite) and JSON nested 1000 deep
    (RecursionError) used to kill the reader thread, ending the recording; both are malformed
    datagrams like any other."""
    huge = b'{"t": 1' + b"0" * 400 + b', "flex": [0, 0, 0, 0, 0]}'
    deep = b'{"t": 0, "flex": ' + b"[" * 100000 + b"]" * 100000 + b"}"
    flex_huge = b'{"t": 0, "flex": [1' + b"0" * 400 + b', 0, 0, 0, 0]}'
    for bad in (huge, deep, flex_huge):
        with pytest.raises(DatagramError):
            parse_datagram(bad)


def test_a_reopened_source_is_a_new_session() -> None:
    # A sender that restarts its clock after the source was closed and opened again: its frames are a
    # new session (time from 0, counters reset), not out-of-order leftovers of the old one.
    src = UdpSource(0)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for start in (50.0, 0.0):  # the second session's clock is behind the first's
            with src:
                addr = src.address
                for i in range(5):
                    send_frame(sock, addr, start + i * 0.01, [0.2] * 5)
                frames = collect(src, 5)
            assert len(frames) == 5, start
            np.testing.assert_allclose([f.t for f in frames], np.arange(5) * 0.01, atol=1e-9)
            assert src.n_received == 5 and src.n_out_of_order == 0
    finally:
        sock.close()


def test_an_oversize_datagram_is_malformed_even_if_it_parses() -> None:
    """A datagram over MAX_DATAGRAM bytes is counted malformed, naming the limit, though its JSON is a
    valid frame (which the parser alone accepts); the frames around it come through."""
    from simglove.glove.udp import MAX_DATAGRAM

    big = json.dumps({"t": 0.5, "flex": [0.3] * 5, "pad": "x" * (MAX_DATAGRAM + 100)}).encode()
    assert len(big) > MAX_DATAGRAM and parse_datagram(big)["t"] == 0.5
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        with UdpSource(0) as src:
            send_frame(sock, src.address, 0.0, [0.2] * 5)
            sock.sendto(big, src.address)
            send_frame(sock, src.address, 1.0, [0.4] * 5)
            frames = collect(src, 2)
            time.sleep(0.05)
        assert [f.flex[0] for f in frames] == pytest.approx([0.2, 0.4])
        assert src.n_malformed == 1 and src.n_received == 3
        assert f"longer than {MAX_DATAGRAM} bytes" in src.last_error
    finally:
        sock.close()

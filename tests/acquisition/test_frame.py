"""The DSP frame codec: layout, CRC, every rejection kind, resynchronisation, chunking."""

from __future__ import annotations

import random
import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sonard.acquisition.frame import (
    FrameDecoder,
    crc16_ccitt_false,
    encode_frame,
    encode_raw,
)
from sonard.cycles.model import Cycle


def make_cycle(seq: int = 7, n: int = 24, paths: int = 6, seed: int = 0) -> Cycle:
    rng = random.Random(seed)
    recs = []
    for k in range(paths):
        cnt = rng.randint(0, 4)
        recs.append((k % n, (k + 1) % n, sorted(rng.randint(100, 30000) for _ in range(cnt))))
    ok = [rng.random() > 0.2 for _ in range(n)]
    return Cycle.from_echo_lists(
        seq, 0.0, recs, n, ok, board_time_us=123456 + seq, flags=rng.randint(0, 3)
    )


def same(a: Cycle, b: Cycle) -> bool:
    return (
        a.seq == b.seq
        and a.board_time_us == b.board_time_us
        and a.flags == b.flags
        and a.echo_lists() == b.echo_lists()
        and a.sensor_ok.tolist() == b.sensor_ok.tolist()
    )


def feed_chunks(dec: FrameDecoder, data: bytes, chunks: list[int]) -> list[Cycle]:
    out: list[Cycle] = []
    i = 0
    for c in chunks:
        out += dec.feed(data[i : i + c])
        i += c
    out += dec.feed(data[i:])
    return out


def test_crc_check_value() -> None:
    assert crc16_ccitt_false(b"123456789") == 0x29B1


def test_layout_matches_spec_byte_for_byte() -> None:
    c = Cycle.from_echo_lists(
        0x1234,
        0.0,
        [(2, 2, [5830.0]), (2, 3, [5902.0, 9120.0]), (3, 2, [])],
        4,
        [True, False, True, True],
        board_time_us=0x01020304,
        flags=3,
    )
    f = encode_frame(c)
    assert f[:2] == b"\xa5\x5a"
    assert f[2] == 1
    assert f[3] == 4
    assert struct.unpack_from("<HIIBH", f, 4) == (0x1234, 0x01020304, 0b1101, 3, 3)
    assert f[17:20] == bytes((2, 2, 1))
    assert struct.unpack_from("<H", f, 20)[0] == 5830
    assert f[22:25] == bytes((2, 3, 2))
    assert struct.unpack_from("<2H", f, 25) == (5902, 9120)
    assert f[29:32] == bytes((3, 2, 0))
    assert len(f) == 34
    assert struct.unpack_from("<H", f, 32)[0] == crc16_ccitt_false(f[2:32])


@pytest.mark.parametrize("mode", ["whole", "halved", "bytes"])
def test_roundtrip_whole_halved_byte_by_byte(mode: str) -> None:
    cycles = [make_cycle(seq=s, seed=s, paths=168) for s in range(5)]
    data = b"".join(encode_frame(c) for c in cycles)
    dec = FrameDecoder()
    if mode == "whole":
        out = dec.feed(data)
    elif mode == "halved":
        out = []
        for c in cycles:
            f = encode_frame(c)
            out += dec.feed(f[: len(f) // 2])
            out += dec.feed(f[len(f) // 2 :])
    else:
        out = [x for b in data for x in dec.feed(bytes([b]))]
    assert len(out) == 5
    assert all(same(a, b) for a, b in zip(out, cycles, strict=True))
    assert out[0].t == pytest.approx(out[0].board_time_us / 1e6)
    assert dec.counters.frames == 5
    assert dec.counters.rejected == 0
    assert dec.counters.garbage_bytes == 0
    assert dec.counters.sync_lost == 0
    assert dec.buffered == 0


def test_sequence_and_time_wrap_on_encode() -> None:
    c = Cycle.from_echo_lists(65537, 0.0, [], 3, board_time_us=2**32 + 5)
    (d,) = FrameDecoder().feed(encode_frame(c))
    assert d.seq == 1
    assert d.board_time_us == 5
    assert d.path_count == 0


def test_encoder_rejects_what_the_frame_cannot_carry() -> None:
    with pytest.raises(ValueError, match="sensor count"):
        encode_frame(Cycle.from_echo_lists(0, 0.0, [], 33))
    with pytest.raises(ValueError, match="sensor index"):
        encode_frame(Cycle.from_echo_lists(0, 0.0, [(0, 5, [1.0])], 4))


def good() -> bytes:
    return encode_raw(1, 10, 4, 0xF, 1, [(0, 0, [1000]), (0, 1, [1100, 2000])])


def with_crc(body: bytes) -> bytes:
    return body + struct.pack("<H", crc16_ccitt_false(body[2:]))


BAD = {
    "version": encode_raw(1, 10, 4, 0xF, 1, [(0, 0, [1000])], version=2),
    "bad_sensor_count": encode_raw(1, 10, 33, 0xF, 1, [(0, 0, [1000])]),
    "bad_path_count": with_crc(struct.pack("<2sBBHIIBH", b"\xa5\x5a", 1, 2, 1, 10, 3, 1, 5)),
    "bad_echo_count": with_crc(
        struct.pack("<2sBBHIIBH", b"\xa5\x5a", 1, 4, 1, 10, 3, 1, 1) + bytes((0, 0, 5)) + b"\0" * 10
    ),
    "bad_sensor_index": encode_raw(1, 10, 4, 0xF, 1, [(0, 4, [1000])]),
    "crc": good()[:-1] + bytes([good()[-1] ^ 0x01]),
}


@pytest.mark.parametrize("kind", sorted(BAD))
def test_each_rejection_kind_is_counted_and_next_frame_survives(kind: str) -> None:
    dec = FrameDecoder()
    data = good() + BAD[kind] + good()
    for mode in ("whole", "bytes"):
        dec = FrameDecoder()
        out = dec.feed(data) if mode == "whole" else [x for b in data for x in dec.feed(bytes([b]))]
        assert len(out) == 2
        assert getattr(dec.counters, kind) == 1, dec.counters
        assert dec.counters.rejected == 1
        assert dec.counters.sync_lost == 0


def test_too_long_is_rejected_without_waiting_for_it() -> None:
    dec = FrameDecoder(max_frame_bytes=64)
    long = encode_raw(1, 10, 8, 0xFF, 1, [(i % 8, i % 8, [1, 2, 3, 4]) for i in range(10)])
    assert dec.feed(long + good()) != []
    assert dec.counters.too_long == 1
    assert dec.counters.frames == 1
    assert dec.buffered == 0


def test_truncated_frame_followed_by_a_good_one() -> None:
    f = encode_frame(make_cycle(paths=20))
    for cut in (3, 5, 16, 17, 30, len(f) - 1):
        dec = FrameDecoder()
        out = dec.feed(good() + f[:cut] + good())
        assert len(out) == 2, cut
        assert dec.counters.truncated == 1, (cut, dec.counters)
        assert dec.counters.rejected == 1


def test_garbage_resync_and_counts() -> None:
    dec = FrameDecoder()
    out = dec.feed(b"\x00\x11\xa5" + good() + b"junk\xa5" + good())
    assert len(out) == 2
    assert dec.counters.sync_lost == 2
    assert dec.counters.garbage_bytes == 3 + 5


def test_garbage_run_split_over_feeds_is_one_sync_loss() -> None:
    dec = FrameDecoder()
    for _ in range(10):
        dec.feed(b"noise")
    dec.feed(good())
    assert dec.counters.sync_lost == 1
    assert dec.counters.garbage_bytes == 50
    assert dec.buffered == 0


def test_flush_counts_partial_frame_and_decodes_frames_behind_it() -> None:
    dec = FrameDecoder()
    # a bogus header claiming many long records swallows a good frame until flush
    bogus = struct.pack("<2sBBHIIBH", b"\xa5\x5a", 1, 32, 1, 10, 3, 1, 600)
    assert dec.feed(bogus) == []
    assert dec.buffered == len(bogus)
    out = dec.flush()
    assert out == []
    assert dec.counters.truncated == 1
    assert dec.buffered == 0
    dec.feed(good()[:9])
    assert dec.flush() == []
    assert dec.counters.truncated == 2


def test_tofs_out_of_order_on_the_wire_are_sorted() -> None:
    (c,) = FrameDecoder().feed(encode_raw(0, 0, 2, 3, 1, [(0, 0, [900, 300])]))
    assert c.tof_us[0, :2].tolist() == [300.0, 900.0]
    assert c.sensor_ok.tolist() == [True, True]


# -- properties ------------------------------------------------------------------------------

record = st.tuples(
    st.integers(0, 23), st.integers(0, 23), st.lists(st.integers(0, 65535), max_size=4)
)
frame_st = st.builds(
    lambda seq, bt, mask, fl, recs: encode_raw(seq, bt, 24, mask, fl, recs),
    st.integers(0, 65535),
    st.integers(0, 2**32 - 1),
    st.integers(0, 2**24 - 1),
    st.integers(0, 255),
    st.lists(record, max_size=12),
)


@st.composite
def corrupted(draw: st.DrawFn) -> bytes:
    f = bytearray(draw(frame_st))
    how = draw(st.sampled_from(["flip", "cut", "sync_only"]))
    if how == "flip":
        i = draw(st.integers(2, len(f) - 1))
        f[i] ^= draw(st.integers(1, 255))
        return bytes(f)
    if how == "cut":
        return bytes(f[: draw(st.integers(1, len(f) - 1))])
    return b"\xa5\x5a"


piece = st.one_of(
    st.tuples(st.just("good"), frame_st),
    st.tuples(st.just("garbage"), st.binary(max_size=40)),
    st.tuples(st.just("bad"), corrupted()),
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(piece, max_size=12), st.data())
def test_property_valid_frames_in_order_any_chunking(
    pieces: list[tuple[str, bytes]], data: st.DataObject
) -> None:
    stream = b"".join(p for _, p in pieces)
    dec0 = FrameDecoder()
    expected_frames = [p for k, p in pieces if k == "good"]
    expected = [x for f in expected_frames for x in dec0.feed(f)]
    assert len(expected) == len(expected_frames)
    outs = []
    for mode in ("whole", "chunks", "bytes"):
        dec = FrameDecoder(max_frame_bytes=512)
        if mode == "whole":
            got = dec.feed(stream)
        elif mode == "chunks":
            sizes = data.draw(st.lists(st.integers(1, 64), max_size=40))
            got = feed_chunks(dec, stream, sizes)
        else:
            got = [x for b in stream for x in dec.feed(bytes([b]))]
        assert dec.buffered <= 512
        got += dec.flush()
        outs.append(got)
        assert [(c.seq, c.board_time_us, c.echo_lists()) for c in got] == [
            (c.seq, c.board_time_us, c.echo_lists()) for c in expected
        ], mode


@settings(max_examples=200, deadline=None)
@given(st.lists(st.binary(max_size=300), max_size=30))
def test_property_no_input_crashes_or_grows_the_buffer(chunks: list[bytes]) -> None:
    dec = FrameDecoder(max_frame_bytes=256)
    for ch in chunks:
        dec.feed(ch)
        assert dec.buffered <= 256
    dec.flush()
    assert dec.buffered == 0
    c = dec.counters
    assert c.bytes == sum(len(ch) for ch in chunks)


def test_random_noise_never_decodes_and_buffer_stays_bounded() -> None:
    rng = np.random.default_rng(1)
    dec = FrameDecoder(max_frame_bytes=1024)
    noise = rng.integers(0, 256, 200_000, dtype=np.uint8).tobytes()
    # a sync pattern every so often makes the decoder try many candidates
    noise = noise.replace(b"\x00\x00", b"\xa5\x5a\x01")
    got = []
    for i in range(0, len(noise), 997):
        got += dec.feed(noise[i : i + 997])
        assert dec.buffered <= 1024
    assert got == []
    assert dec.counters.rejected > 0


@settings(max_examples=100, deadline=None)
@given(st.lists(record, max_size=30), st.integers(0, 65535), st.integers(0, 3))
def test_property_vectorised_encoder_equals_the_simple_one(
    recs: list[tuple[int, int, list[int]]], seq: int, flags: int
) -> None:
    recs = [(tx, rx, sorted(t)) for tx, rx, t in recs]
    c = Cycle.from_echo_lists(
        seq,
        0.0,
        [(tx, rx, [float(v) for v in t]) for tx, rx, t in recs],
        24,
        board_time_us=seq * 7,
        flags=flags,
    )
    assert encode_frame(c) == encode_raw(seq, seq * 7, 24, (1 << 24) - 1, flags, recs)


def test_encoder_rounds_and_clips_times() -> None:
    c = Cycle.from_echo_lists(0, 0.0, [(0, 0, [-5.0, 12.6, 70000.0])], 1)
    (d,) = FrameDecoder().feed(encode_frame(c))
    assert d.echo_lists() == [(0, 0, [0.0, 13.0, 65535.0])]


# -- a frame cut short never swallows the next one (issue 17) --------------------------------


def _frame_with_crc_tail(tail: bytes, seq: int = 3) -> bytes:
    """A valid frame whose stored CRC ends with ``tail`` (found by varying the board time)."""
    recs = [(k % 24, (k + 2) % 24, [800 + 37 * k, 5000 + k]) for k in range(9)]
    base = encode_raw(seq, 0, 24, 0xFFFFFF, 1, recs)
    for bt in range(1, 2_000_000):
        f = _with_bt(base, bt)
        if f.endswith(tail):
            return f
    raise AssertionError("no board time gives that CRC")


def _with_bt(frame: bytes, bt: int) -> bytes:
    body = bytearray(frame[:-2])
    struct.pack_into("<I", body, 6, bt)
    return with_crc(bytes(body))


def _feed(dec: FrameDecoder, data: bytes, mode: str) -> list[Cycle]:
    if mode == "whole":
        out = dec.feed(data)
    elif mode == "halved":
        h = len(data) // 2
        out = dec.feed(data[:h]) + dec.feed(data[h:])
    else:
        out = [c for b in data for c in dec.feed(bytes([b]))]
    return out


@pytest.mark.parametrize("mode", ["whole", "halved", "bytes"])
@pytest.mark.parametrize("missing", [1, 2])
def test_frame_cut_by_the_next_frames_sync_does_not_swallow_it(mode: str, missing: int) -> None:
    # cut `missing` bytes short, and those bytes equal the next frame's first ones: the short
    # frame's CRC passes on the next frame's head (1 cut in 256 for one byte)
    short = _frame_with_crc_tail(b"\xa5" if missing == 1 else b"\xa5\x5a")
    nxt = encode_frame(make_cycle(seq=40, paths=10, seed=4))
    after = encode_frame(make_cycle(seq=41, paths=3, seed=5))
    dec = FrameDecoder()
    got = _feed(dec, good() + short[:-missing] + nxt + after, mode)
    got += dec.flush()
    assert [c.seq for c in got] == [1, 3, 40, 41]
    assert same(got[2], make_cycle(seq=40, paths=10, seed=4))
    assert dec.counters.frames == 4
    assert dec.counters.overlapped == 1
    assert dec.counters.garbage_bytes == 0
    assert dec.counters.rejected == 0


@pytest.mark.parametrize("mode", ["whole", "halved", "bytes"])
def test_good_frame_ending_in_a5_then_noise_and_frames(mode: str) -> None:
    f = _frame_with_crc_tail(b"\xa5")
    dec = FrameDecoder()
    got = _feed(dec, f + good() + f + b"\x5a\x00junk" + good() + f, mode) + dec.flush()
    assert [c.seq for c in got] == [3, 1, 3, 1, 3]
    assert dec.counters.overlapped == 0
    assert dec.counters.rejected == 0
    # the 0xA5 of the CRC is not garbage; "\x5a\x00junk" is (the tail's sync fails silently)
    assert dec.counters.garbage_bytes == 6
    assert dec.counters.sync_lost == 1


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(frame_st, st.integers(0, 3)), min_size=1, max_size=8), st.data())
def test_property_a_cut_frame_never_costs_the_frame_behind_it(
    items: list[tuple[bytes, int]], data: st.DataObject
) -> None:
    # every other frame is cut short by 0..3 bytes; all whole frames come out, in order
    stream = b""
    whole = []
    for k, (f, cut) in enumerate(items):
        if k % 2 and cut:
            stream += f[:-cut]
        else:
            stream += f
            whole.append(f)
    want = [(c.seq, c.board_time_us, c.echo_lists()) for f in whole for c in FrameDecoder().feed(f)]
    mode = data.draw(st.sampled_from(["whole", "halved", "bytes"]))
    dec = FrameDecoder()
    got = [(c.seq, c.board_time_us, c.echo_lists()) for c in _feed(dec, stream, mode) + dec.flush()]
    it = iter(got)
    assert all(w in it for w in want), (want, got)  # a subsequence: extras only from cut ones

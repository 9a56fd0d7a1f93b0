"""8-bit greyscale images as PGM (P5) or PNG bytes: decode and encode, numpy + zlib only."""

from __future__ import annotations

import struct
import zlib

import numpy as np
from numpy.typing import NDArray

Image = NDArray[np.uint8]
_PNG_SIG = b"\x89PNG\r\n\x1a\n"


class ImageFormatError(ValueError):
    """Not an 8-bit greyscale PGM or PNG."""


def decode(data: bytes) -> Image:
    """An 8-bit greyscale image from PGM (P5, maxval ≤ 255) or PNG (colour type 0, depth 8)."""
    if data.startswith(b"P5"):
        return _decode_pgm(data)
    if data.startswith(_PNG_SIG):
        return _decode_png(data)
    raise ImageFormatError("neither a binary PGM (P5) nor a PNG")


def _decode_pgm(data: bytes) -> Image:
    fields: list[bytes] = []
    i = 2
    while len(fields) < 3:
        while i < len(data) and data[i:i + 1].isspace():
            i += 1
        if data[i:i + 1] == b"#":
            while i < len(data) and data[i:i + 1] not in (b"\n", b"\r"):
                i += 1
            continue
        j = i
        while j < len(data) and not data[j:j + 1].isspace():
            j += 1
        if j == i:
            raise ImageFormatError("PGM header ends early")
        fields.append(data[i:j])
        i = j
    try:
        w, h, maxval = (int(f) for f in fields)
    except ValueError:
        raise ImageFormatError("PGM header is not numeric") from None
    if maxval > 255 or w <= 0 or h <= 0:
        raise ImageFormatError(f"PGM {w}×{h} maxval {maxval}: only 8-bit images")
    body = data[i + 1:i + 1 + w * h]
    if len(body) != w * h:
        raise ImageFormatError(f"PGM body has {len(body)} of {w * h} bytes")
    return np.frombuffer(body, dtype=np.uint8).reshape(h, w).copy()


def _paeth(a: NDArray[np.int32], b: NDArray[np.int32], c: NDArray[np.int32]) -> NDArray[
        np.int32]:
    p = a + b - c
    pa, pb, pc = np.abs(p - a), np.abs(p - b), np.abs(p - c)
    out: NDArray[np.int32] = np.where((pa <= pb) & (pa <= pc), a, np.where(pb <= pc, b, c))
    return out


def _decode_png(data: bytes) -> Image:
    pos = 8
    idat = b""
    w = h = 0
    while pos + 8 <= len(data):
        (n,) = struct.unpack(">I", data[pos:pos + 4])
        kind = data[pos + 4:pos + 8]
        body = data[pos + 8:pos + 8 + n]
        pos += 12 + n
        if kind == b"IHDR":
            w, h, depth, colour, _, _, interlace = struct.unpack(">IIBBBBB", body)
            if depth != 8 or colour != 0 or interlace != 0:
                raise ImageFormatError("PNG must be 8-bit greyscale, not interlaced")
        elif kind == b"IDAT":
            idat += body
        elif kind == b"IEND":
            break
    if w == 0 or h == 0:
        raise ImageFormatError("PNG without IHDR")
    try:
        raw = zlib.decompress(idat)
    except zlib.error as e:
        raise ImageFormatError(f"PNG data: {e}") from None
    if len(raw) != h * (w + 1):
        raise ImageFormatError("PNG data has the wrong size")
    rows = np.frombuffer(raw, dtype=np.uint8).reshape(h, w + 1)
    out = np.zeros((h, w), dtype=np.int32)
    prev = np.zeros(w, dtype=np.int32)
    for r in range(h):  # PNG filters are defined row by row (left neighbour: sequential)
        f, line = int(rows[r, 0]), rows[r, 1:].astype(np.int32)
        if f == 0:
            cur = line
        elif f == 2:
            cur = (line + prev) & 0xFF
        elif f == 1:
            cur = np.cumsum(line) & 0xFF
        elif f in (3, 4):
            cur = np.zeros(w, dtype=np.int32)
            for x in range(w):
                left = cur[x - 1] if x else 0
                up, ul = prev[x], (prev[x - 1] if x else 0)
                pred = ((left + up) // 2 if f == 3 else
                        int(_paeth(np.array(left), np.array(up), np.array(ul))))
                cur[x] = (line[x] + pred) & 0xFF
        else:
            raise ImageFormatError(f"PNG filter {f}")
        out[r] = cur
        prev = cur
    return out.astype(np.uint8)


def encode_pgm(img: Image) -> bytes:
    h, w = img.shape
    return f"P5\n{w} {h}\n255\n".encode() + np.ascontiguousarray(img, dtype=np.uint8).tobytes()


def encode_png(img: Image) -> bytes:
    h, w = img.shape
    raw = np.hstack([np.zeros((h, 1), dtype=np.uint8), np.asarray(img, dtype=np.uint8)])

    def chunk(kind: bytes, body: bytes) -> bytes:
        return (struct.pack(">I", len(body)) + kind + body
                + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF))

    return (_PNG_SIG + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw.tobytes(), 6)) + chunk(b"IEND", b""))

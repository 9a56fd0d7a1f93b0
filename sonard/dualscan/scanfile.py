"""Read and write recorded dual-scan files (JSON Lines) and the images beside them."""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from pathlib import Path

from sonard.dualscan.images import Image, ImageFormatError, decode, encode_pgm, encode_png
from sonard.dualscan.record import (
    DualScanRecord,
    ImageRef,
    ScanRecordError,
    is_dualscan,
    parse_record,
)
from sonard.errors import InputFileError
from sonard.jsonlines import load_line, numbered_lines


class ScanFileError(InputFileError):
    """A recorded dual-scan file (or one of its images) is malformed."""


def sniff(path: str | Path) -> bool:
    """Whether the first non-empty line of ``path`` is a dual-scan record."""
    try:
        with open(path, encoding="utf-8") as fh:
            for line in fh:
                if line.strip():
                    try:
                        return is_dualscan(json.loads(line))
                    except (ValueError, RecursionError):  # not JSON, or nested too deeply
                        return False
    except (OSError, UnicodeDecodeError):
        return False
    return False


def iter_scans(path: str | Path) -> Iterator[tuple[DualScanRecord, list[tuple[int, Image]]]]:
    """Each record with its images loaded (step, image); errors name file, line and field."""
    p = Path(path)
    # binary-safe lines and JSON that names the line (not UTF-8, NaN, nested too deeply)
    for n, line in numbered_lines(p, ScanFileError):
        try:
            rec = parse_record(load_line(line, str(p), n, ScanFileError))
        except ScanRecordError as e:
            raise ScanFileError(str(p), n, e.field, e.reason) from None
        images: list[tuple[int, Image]] = []
        for k, ref in enumerate(rec.images):
            f = p.parent / ref.file
            try:
                images.append((ref.step, decode(f.read_bytes())))
            except OSError as e:
                raise ScanFileError(str(p), n, f"images[{k}].file",
                                    f"{f}: {e.strerror or 'cannot read'}") from None
            except ImageFormatError as e:
                raise ScanFileError(str(p), n, f"images[{k}].file", f"{f}: {e}") from None
        yield rec, images


def write_scans(path: str | Path, scans: Sequence[tuple[DualScanRecord, Sequence[Image]]],
                image_format: str = "pgm") -> None:
    """Write records; each record's images (in the order of its ``images``) go beside it."""
    p = Path(path)
    with open(p, "w", encoding="utf-8") as fh:
        for rec, imgs in scans:
            refs: list[ImageRef] = []
            for ref, img in zip(rec.images, imgs, strict=True):
                name = ref.file or f"{p.stem}_{rec.seq:04d}_{ref.step:03d}.{image_format}"
                data = encode_png(img) if name.endswith(".png") else encode_pgm(img)
                (p.parent / name).write_bytes(data)
                refs.append(ImageRef(ref.step, name))
            out = DualScanRecord(rec.seq, rec.t, rec.angles, rec.d1, rec.d2, rec.pose,
                                 tuple(refs))
            fh.write(json.dumps(out.as_record(), separators=(",", ":")) + "\n")

"""What the importers share: progress on stderr, the bad-input policy, the atomic output
file and pose interpolation."""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np
import pytest

from sonard.importers.common import (
    AtomicJsonLines,
    BadInput,
    ImportInputError,
    Progress,
    interpolate_poses,
)


def test_progress_lines_when_not_a_terminal() -> None:
    out = io.StringIO()
    p = Progress("carmen", 200.0, stream=out, period_s=0.0)
    p.update(50.0, "line 10")
    p.update(100.0, "line 20")
    p.close()
    assert out.getvalue().splitlines() == [
        "sonard import carmen:  25.0 % line 10",
        "sonard import carmen:  50.0 % line 20",
    ]
    quiet = io.StringIO()
    Progress("carmen", 1.0, stream=quiet, period_s=0.0, enabled=False).update(1.0, "x")
    slow = io.StringIO()
    Progress("carmen", 1.0, stream=slow, period_s=60.0).update(1.0, "x")  # a short file
    assert quiet.getvalue() == slow.getvalue() == ""


def test_bad_input_stops_or_counts() -> None:
    err = ImportInputError("f.log", 7, "ODOM", "2 fields, need 9")
    assert str(err) == "f.log:7: ODOM: 2 fields, need 9"
    with pytest.raises(ImportInputError):
        BadInput().report(err)
    bad = BadInput(skip_bad=True)
    bad.report(err)
    assert bad.count == 1


def test_atomic_output(tmp_path: Path) -> None:
    dest = tmp_path / "c.jsonl"

    def failing_import() -> None:
        with AtomicJsonLines(dest) as w:
            w.write({"seq": 0})
            raise RuntimeError("import failed")

    with pytest.raises(RuntimeError):
        failing_import()
    assert list(tmp_path.iterdir()) == []
    with AtomicJsonLines(dest) as w:
        w.write({"header": {}}, count=False)
        w.write({"seq": 0})
    assert w.count == 1
    assert dest.read_text() == '{"header":{}}\n{"seq":0}\n'


def test_interpolate_poses() -> None:
    ts = np.array([0.0, 1.0])
    poses = np.array([[0.0, 0.0, 3.0], [2.0, 1.0, -3.0]])
    x, y, th = interpolate_poses(ts, poses, 0.5) or (0.0, 0.0, 0.0)
    assert (x, y) == pytest.approx((1.0, 0.5))
    assert abs(abs(th) - math.pi) < 1e-9  # across ±π the short way
    assert interpolate_poses(ts, poses, -1.0) == (0.0, 0.0, 3.0)
    assert interpolate_poses(ts, poses, 5.0) == (2.0, 1.0, -3.0)
    assert interpolate_poses(np.zeros(0), np.zeros((0, 3)), 1.0) is None

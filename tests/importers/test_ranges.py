"""``sonard import ranges`` with config/scitos.toml: the SCITOS table's clockwise numbering,
ranges → direct echoes, no echo at 5.0, bad rows; the real table when present."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from tests.conftest import CONFIG_DIR
from tests.conftest import jsonl_records as records
from tests.conftest import run_sonard as sonard

SCITOS = CONFIG_DIR / "scitos.toml"
C = math.sqrt(1.402 * 287.0 * 293.15)  # speed of sound at 20 °C (interfaces.md 1)


def row(ranges: list[float], label: str = "Move-Forward") -> str:
    return ",".join(f"{v:.3f}" for v in ranges) + f",{label}\n"


def test_columns_clockwise_to_the_ring(tmp_path: Path) -> None:
    """Table column k looks at −15°·(k − 1): column 1 → sensor 0 (front), column 2 → 23
    (−15°, front right), column 7 → 18 (−90°, right), column 19 → 6 (+90°, left)."""
    r0 = [1.0 + 0.1 * k for k in range(24)]
    r1 = list(r0)
    r1[4] = 5.0  # column 5: no echo
    table = tmp_path / "t.csv"
    table.write_text(row(r0) + "\n" + row(r1, "Sharp-Right-Turn"))
    out = tmp_path / "c.jsonl"
    r = sonard("import", "ranges", table, "--config", SCITOS, "--out", out)
    assert r.returncode == 0, r.stderr
    c = records(out)
    assert [x["t"] for x in c] == pytest.approx([0.0, 1.0 / 9.0], abs=1e-5)
    assert all("odom" not in x and "laser" not in x for x in c)
    d0 = {e[0]: C * e[2][0] * 1e-6 / 2.0 for e in c[0]["echoes"]}
    assert sorted(d0) == list(range(24))
    assert all(e[0] == e[1] for e in c[0]["echoes"])  # direct echoes only
    for col, sensor in ((1, 0), (2, 23), (7, 18), (19, 6), (24, 1)):
        assert d0[sensor] == pytest.approx(r0[col - 1], abs=1e-5)
        heading = (15.0 * sensor) % 360.0
        assert heading == pytest.approx((-15.0 * (col - 1)) % 360.0)
    e1 = {e[0]: e[2] for e in c[1]["echoes"]}
    assert e1[(24 - 4) % 24] == []  # column 5 → sensor 20: listened, no echo


def test_bad_rows(tmp_path: Path) -> None:
    good = row([1.0] * 24)
    table = tmp_path / "t.csv"
    table.write_text(good + "1.0,2.0,Move-Forward\n" + good + row([1.0] * 23 + [-1.0]) + good)
    out = tmp_path / "c.jsonl"
    r = sonard("import", "ranges", table, "--config", SCITOS, "--out", out)
    assert r.returncode == 2
    assert f"{table}:2:" in r.stderr
    assert not out.exists()
    r = sonard("import", "ranges", table, "--config", SCITOS, "--out", out, "--skip-bad")
    assert r.returncode == 0, r.stderr
    assert "2 bad lines skipped" in r.stderr
    assert f"{table}:4: column 24" in r.stderr
    c = records(out)
    assert [x["t"] for x in c] == pytest.approx([0.0, 2 / 9.0, 4 / 9.0], abs=1e-5)  # row times


def test_real_scitos_table(real_data: Path, tmp_path: Path) -> None:
    out, res = tmp_path / "c.jsonl", tmp_path / "r.jsonl"
    r = sonard("import", "ranges", real_data / "scitos-g5-24sonar.csv", "--config", SCITOS,
               "--out", out)
    assert r.returncode == 0, r.stderr
    c = records(out)
    assert len(c) == 5456
    # wall following clockwise round the room: the wall is on the robot's left, so the
    # left sensors (+60° … +120°: ring 4 … 8) read nearer than the right ones (16 … 20)
    def mean_range(sensors: range) -> float:
        vals = [C * e[2][0] * 1e-6 / 2 for x in c for e in x["echoes"] if e[0] in sensors and e[2]]
        return sum(vals) / len(vals)

    assert mean_range(range(4, 9)) < 0.6 * mean_range(range(16, 21))
    head = tmp_path / "head.jsonl"
    head.write_text("".join(out.read_text().splitlines(keepends=True)[:61]))
    r = sonard("replay", head, "--config", SCITOS, "--out", res)
    assert r.returncode == 0, r.stderr
    assert len(records(res)) == 60


@pytest.mark.parametrize("sep", [",", ";", "\t", " "])
def test_header_comments_separators_and_truncated_last_row(tmp_path: Path, sep: str) -> None:
    """A header row, comment lines, CRLF and any of , ; tab blank as separator read the same;
    a last row cut off without its line end is dropped and said so; the same row in the middle
    of the file is an error naming its line."""
    r0 = [1.0 + 0.1 * k for k in range(24)]
    good = sep.join(f"{v:.3f}" for v in r0) + sep + "Move-Forward\r\n"
    head = sep.join(f"US{k + 1}" for k in range(24)) + sep + "Class\r\n"
    table = tmp_path / "t.csv"
    table.write_bytes((head + "# a comment\r\n" + good + good + good[:40]).encode())
    out = tmp_path / "c.jsonl"
    r = sonard("import", "ranges", table, "--config", SCITOS, "--out", out)
    assert r.returncode == 0, r.stderr
    assert f"{table}:1: header row skipped (US1, US2, US3, …)" in r.stderr
    assert f"dropped the unterminated last row (truncated file): {table}:5:" in r.stderr
    c = records(out)
    assert len(c) == 2
    d0 = {e[0]: C * e[2][0] * 1e-6 / 2.0 for e in c[0]["echoes"]}
    assert d0[0] == pytest.approx(r0[0], abs=1e-5)
    assert d0[23] == pytest.approx(r0[1], abs=1e-5)
    table.write_bytes((good + good[:40] + "\n" + good).encode())
    r = sonard("import", "ranges", table, "--config", SCITOS, "--out", out)
    assert r.returncode == 2
    assert f"{table}:2:" in r.stderr
    assert "Traceback" not in r.stderr
    table.write_bytes((head + head + good).encode())  # a second header is an error
    r = sonard("import", "ranges", table, "--config", SCITOS, "--out", out)
    assert r.returncode == 2
    assert f"{table}:2: range: not a number" in r.stderr

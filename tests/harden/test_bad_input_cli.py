"""Every bad input a user can hand ``sonard replay`` / ``check-config`` exits 2 with one line
naming the file, line and field — never a traceback, never silently used (issue 17).

The cases the issue names run as real subprocesses, as a user would type the commands; the
further variants of a kind run ``sonard.cli.main`` in-process (the same code, faster), with
every warning turned into an error."""

from __future__ import annotations

import contextlib
import io
import json
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from sonard.cli import main
from tests.conftest import CONFIG_DIR, ROOT

XR = str(CONFIG_DIR / "xr4000.toml")
GOOD = {"seq": 0, "t": 0.0, "echoes": [[0, 0, [3000.0]], [0, 1, [3100.0]], [1, 1, [2900.0]]]}


def sonard(*args: str, in_process: bool = False) -> subprocess.CompletedProcess[str]:
    if in_process:
        err = io.StringIO()
        with contextlib.redirect_stderr(err), warnings.catch_warnings():
            warnings.simplefilter("error")
            code = main(list(args))
        return subprocess.CompletedProcess(args, code, "", err.getvalue())
    return subprocess.run(
        [sys.executable, "-m", "sonard", *args],
        capture_output=True, text=True, timeout=120, cwd=ROOT, check=False,
    )


def clean_error(r: subprocess.CompletedProcess[str], *names: str) -> None:
    """Exit 2, one error line naming what is wrong, no traceback and no numpy warning."""
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    assert "Warning" not in r.stderr, r.stderr
    assert "error:" in r.stderr
    for n in names:
        assert n in r.stderr, (n, r.stderr)


def cycles_file(tmp: Path, *lines: str | dict[str, object]) -> Path:
    f = tmp / "c.jsonl"
    f.write_text("".join((x if isinstance(x, str) else json.dumps(x)) + "\n" for x in lines))
    return f


def with_(**kw: object) -> dict[str, object]:
    d = json.loads(json.dumps(GOOD))
    d.update(kw)
    return d


BAD_LINES: list[tuple[str, str, str]] = [
    ("deeply_nested", "[" * 100_000 + "]" * 100_000, "not JSON"),
    ("nan_t", '{"seq": 1, "t": NaN, "echoes": []}', "t:"),
    ("tof_1e300", json.dumps(with_(seq=1, t=1.0, echoes=[[0, 0, [1e300]]])), "echoes.0.2.0"),
    ("odom_nan", '{"seq":1,"t":1,"echoes":[],"odom":{"x_m":NaN,"y_m":0,"theta_rad":0}}',
     "odom.x_m"),
    ("odom_infinity",
     '{"seq":1,"t":1,"echoes":[],"odom":{"x_m":0,"y_m":Infinity,"theta_rad":0}}', "odom.y_m"),
    ("odom_bool", json.dumps(with_(seq=1, t=1.0, odom={"x_m": True, "y_m": 0, "theta_rad": 0})),
     "odom.x_m"),
    ("seq_string", json.dumps(with_(seq="1", t=1.0)), "seq"),
    ("laser_increment_0", json.dumps(with_(seq=1, t=1.0, laser={
        "angle_min_rad": 0.0, "angle_increment_rad": 0.0, "ranges_m": [1.0, 2.0]})),
     "laser.angle_increment_rad"),
    ("laser_increment_nan", '{"seq":1,"t":1,"echoes":[],"laser":{"angle_min_rad":0,'
     '"angle_increment_rad":NaN,"ranges_m":[1.0]}}', "laser.angle_increment_rad"),
    ("laser_range_1e6", json.dumps(with_(seq=1, t=1.0, laser={
        "angle_min_rad": 0.0, "angle_increment_rad": 0.01, "ranges_m": [0.0, 1e6]})),
     "laser.ranges_m"),
    ("laser_40000_beams", json.dumps(with_(seq=1, t=1.0, laser={
        "angle_min_rad": -3.14, "angle_increment_rad": 1.5e-4, "ranges_m": [1.0] * 40_000})),
     "laser_max_beams"),
    ("decreasing_t", json.dumps(with_(seq=1, t=-1.0)), "t: -1.0 is before"),
    ("path_not_in_ring", json.dumps(with_(seq=1, t=1.0, echoes=[[0, 12, [3000.0]]])),
     "path (0, 12) is not an echo path"),
    ("duplicate_path", json.dumps(with_(seq=1, t=1.0, echoes=[[0, 0, [3000.0]], [0, 0, [10.0]]])),
     "path (0, 0) given twice"),
]


# the cases issue 17 names, run as subprocesses; the rest in-process
NAMED_IN_ISSUE = {
    "deeply_nested", "nan_t", "tof_1e300", "odom_nan", "odom_infinity", "odom_bool",
    "laser_increment_0", "laser_increment_nan", "decreasing_t", "path_not_in_ring",
}


@pytest.mark.parametrize(("kind", "line", "named"), BAD_LINES, ids=[k for k, _, _ in BAD_LINES])
def test_bad_cycle_line_exits_2_naming_file_line_and_field(
    tmp_path: Path, kind: str, line: str, named: str
) -> None:
    f = cycles_file(tmp_path, GOOD, line, with_(seq=2, t=2.0))
    r = sonard("replay", str(f), "--config", XR, "--quiet", in_process=kind not in NAMED_IN_ISSUE)
    clean_error(r, f"{f}:2", named)


def test_skip_bad_counts_every_kind_and_processes_the_rest(tmp_path: Path) -> None:
    lines = [line for _, line, _ in BAD_LINES]
    f = cycles_file(tmp_path, GOOD, *lines, with_(seq=99, t=9.0))
    with f.open("ab") as fh:
        fh.write(b"\xff\xfe\x00binary\x80\n")  # a line that is not UTF-8
    out = tmp_path / "r.jsonl"
    r = sonard("replay", str(f), "--config", XR, "--skip-bad", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    assert "Warning" not in r.stderr
    assert f"{len(lines) + 1} bad lines skipped" in r.stderr
    assert [json.loads(x)["seq"] for x in out.read_text().splitlines()] == [0, 99]


def test_binary_cycles_file_exits_2(tmp_path: Path) -> None:
    f = tmp_path / "c.jsonl"
    f.write_bytes(bytes(range(255, -1, -1)) * 40)
    clean_error(sonard("replay", str(f), "--config", XR), str(f), "not UTF-8")


@pytest.mark.parametrize(
    ("content", "named"),
    [
        (b"\x89PNG\r\n\x1a\n\x00\x00\xff\xfe" * 50, "not UTF-8"),
        (b'{"segments": [{"p1": [0, NaN], "p2": [1, 1]}]}', "segments.0.p1.1"),
        (b'{"segments": [{"p1": [0, 0], "p2": [1, Infinity]}]}', "segments.0.p2.1"),
        (b'{"segments": [{"p1": [0, 0], "p2": [1, 1], "observations": true}]}',
         "segments.0.observations"),
        (b'{"segments": [{"p1": ["0", 0], "p2": [1, 1]}]}', "segments.0.p1.0"),
        (b"[" * 100_000, "not JSON"),
    ],
    ids=["binary", "nan", "infinity", "bool_int", "string_number", "deeply_nested"],
)
def test_bad_map_exits_2(tmp_path: Path, content: bytes, named: str) -> None:
    m = tmp_path / "m.json"
    m.write_bytes(content)
    f = cycles_file(tmp_path, GOOD)
    named_in_issue = named in ("not UTF-8", "segments.0.p1.1")
    r = sonard("replay", str(f), "--config", XR, "--map", str(m), in_process=not named_in_issue)
    clean_error(r, str(m), named)


@pytest.mark.parametrize("option", ["--out", "--map-out"])
@pytest.mark.parametrize("where", ["a_directory", "missing_directory"])
def test_output_paths_are_checked_before_any_work(tmp_path: Path, option: str, where: str) -> None:
    target = tmp_path if where == "a_directory" else tmp_path / "nowhere" / "x.json"
    # a file whose processing would fail at its last line: the output error must come first
    f = cycles_file(tmp_path, GOOD, with_(seq=1, t=1.0), '{"broken')
    r = sonard("replay", str(f), "--config", XR, option, str(target))
    clean_error(r, option, "directory")
    assert f"{f}:3" not in r.stderr  # nothing was read: the check came before the work


@pytest.mark.parametrize(
    ("toml", "key"),
    [
        ("[sensors]\nfirst_angle_deg = nan\n", "sensors.first_angle_deg"),
        ("[sensors]\nrange_max_m = inf\n", "sensors.range_max_m"),
        ('[sensors]\ncount = "24"\n', "sensors.count"),
        ("[sensors]\ncount = true\n", "sensors.count"),
        ("[sensors]\ncount = 24.0\n", "sensors.count"),
        ("[daemon]\npublish_echoes = 1\n", "daemon.publish_echoes"),
        ('[daemon]\ncycle_period_s = "0.25"\n', "daemon.cycle_period_s"),
        ("[localization]\ninitial_pose = [0.0, nan, 0.0]\n", "localization.initial_pose[1]"),
        ('[localization]\ninitial_pose = [0.0, "1", 0.0]\n', "localization.initial_pose[1]"),
        ("[[sensors.mount]]\nx_m = 0.1\ny_m = 0.0\nheading_deg = nan\n"
         "[[sensors.mount]]\nx_m = 0.0\ny_m = 0.1\nheading_deg = 90.0\n",
         "sensors.mount[0].heading_deg"),
        ("[inputs]\nlaser_max_beams = -inf\n", "inputs.laser_max_beams"),
    ],
    ids=["nan", "inf", "string_int", "bool_int", "float_int", "int_bool", "string_float",
         "nan_in_tuple", "string_in_tuple", "mount_heading_nan", "inf_int"],
)
def test_check_config_rejects_non_finite_and_coerced_values(
    tmp_path: Path, toml: str, key: str
) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(toml)
    named_in_issue = ("nan" in toml and "initial" not in toml) or "inf\n" in toml or '"24"' in toml
    clean_error(sonard("check-config", str(f), in_process=not named_in_issue), str(f), key)


def test_check_config_still_takes_an_integer_for_a_float(tmp_path: Path) -> None:
    f = tmp_path / "ok.toml"
    f.write_text("[sensors]\nradius_m = 1\n[localization]\ninitial_pose = [1, 2, 0]\n")
    r = sonard("check-config", str(f), in_process=True)
    assert r.returncode == 0, r.stderr

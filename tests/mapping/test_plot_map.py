"""``sonard plot map``: a figure from result records and a built map."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import pytest

from sonard.errors import InputFileError
from sonard.geometry.pose import Pose2
from sonard.localization.types import PoseEstimate
from sonard.mapping.global_map import GlobalMap
from sonard.maps import write_map

ROOM = [((-1.0, -1.5), (4.0, -1.5)), ((4.0, -1.5), (4.0, 2.0)), ((4.0, 2.0), (1.5, 2.0)),
        ((0.7, 2.0), (-1.0, 2.0)), ((-1.0, 2.0), (-1.0, -1.5))]


def drive(observe, rng, tmp_path: Path) -> tuple[Path, Path, GlobalMap]:  # type: ignore[no-untyped-def]
    gm = GlobalMap()
    odo = Pose2(0.0, 0.0, 0.0)
    records = []
    for k in range(120):
        s = k / 119
        truth = Pose2(3.0 * s, 0.8 * math.sin(math.pi * s), 0.5 * math.cos(math.pi * s))
        if k:
            prev = Pose2(3.0 * (k - 1) / 119, 0.8 * math.sin(math.pi * (k - 1) / 119),
                         0.5 * math.cos(math.pi * (k - 1) / 119))
            d = truth.relative_to(prev)
            odo = odo.compose(Pose2(d.x * 1.05, d.y, d.theta + 0.05 * math.hypot(d.x, d.y)))
        cov = np.diag([4e-4, 4e-4, 1e-4]) * (1 + 0.5 * math.sin(k / 10) ** 2)
        e = PoseEstimate(Pose2(truth.x + rng.normal(0, 0.01), truth.y + rng.normal(0, 0.01),
                               truth.theta + rng.normal(0, 0.005)), cov)
        lines = [observe(w, truth, rng, sigma_rho=0.015, sigma_theta=0.02, sigma_end=0.05)
                 for w in ROOM
                 if min(math.dist(truth.to_world(np.zeros((1, 2)))[0], p) for p in w) < 3.5]
        gm.integrate(e, lines, 0.25 * k)
        if k % 4 == 3:
            gm.consolidate()
        rec = {"seq": k, "t": 0.25 * k, "lines": [ln.as_record() for ln in lines],
               "pose": e.as_record(), "odom": {"x_m": odo.x, "y_m": odo.y, "theta_rad": odo.theta}}
        records.append(json.dumps(rec))
    gm.consolidate()
    res = tmp_path / "results.jsonl"
    res.write_text("\n".join(records) + "\n", encoding="utf-8")
    m = tmp_path / "map.json"
    write_map(m, gm.to_line_map())
    return res, m, gm


def test_plot_map_writes_a_png(observe, rng, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    pytest.importorskip("matplotlib")
    from sonard.plots.map import run_map

    res, m, gm = drive(observe, rng, tmp_path)
    assert len(gm.published()) == len(ROOM)
    out = tmp_path / "fig.png"
    args = argparse.Namespace(results=str(res), map_out=str(m), out=str(out), config=None)
    assert run_map(args) == 0
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(data) > 20_000


def test_plot_map_names_the_bad_line(tmp_path: Path) -> None:
    from sonard.plots.map import read_results

    f = tmp_path / "r.jsonl"
    f.write_text('{"seq": 0, "pose": null}\n{"seq": 1, "pose": {"x_m": 1}}\n', encoding="utf-8")
    with pytest.raises(InputFileError, match=r"r\.jsonl:2: pose"):
        read_results(f)
    f.write_text("{nope\n", encoding="utf-8")
    with pytest.raises(InputFileError, match=r"r\.jsonl:1"):
        read_results(f)

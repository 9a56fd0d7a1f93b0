"""Row counts of the two-step fault detection (7.3–7.5) and the worked example of 7.5."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonard.config.model import SonardConfig
from sonard.config.sensors import MountConfig, SensorsConfig
from sonard.faults.rows import AssessmentRows

# the worked example of 7.5, sensor S18 falsified (printed to three decimals)
CS = [1.000, 0.714, 0.286, 0.143, 0.701, 0.552, 0.557, 0.598, 0.163, 0.181, 0.585, 0.556,
      0.702, 0.848, 0.143, 0.429, 0.143, 0.000, 0.286, 0.143, 0.376, 0.429, 0.429, 1.000]
CN = [0.709, 0.511, 0.261, 0.417, 0.557, 0.783, 0.752, 0.671, 0.644, 0.642, 0.808, 0.876,
      0.777, 0.563, 0.194, 0.164, 0.179, 0.000, 0.295, 0.375, 0.437, 0.766, 0.936, 0.880]
CO = [0.757, 0.544, 0.265, 0.371, 0.581, 0.745, 0.719, 0.659, 0.564, 0.565, 0.771, 0.822,
      0.764, 0.610, 0.185, 0.208, 0.173, 0.000, 0.293, 0.336, 0.427, 0.709, 0.852, 0.900]
# faultless (7.3, 7.4, 7.5)
CS0 = [1.000, 0.714, 0.286, 0.143, 0.701, 0.552, 0.557, 0.598, 0.163, 0.181, 0.585, 0.556,
       0.702, 0.848, 0.286, 0.571, 0.149, 0.292, 0.286, 0.143, 0.376, 0.429, 0.429, 1.000]
CN0 = [0.709, 0.511, 0.261, 0.417, 0.557, 0.783, 0.752, 0.671, 0.644, 0.642, 0.808, 0.876,
       0.777, 0.563, 0.226, 0.199, 0.145, 0.483, 0.502, 0.573, 0.530, 0.766, 0.936, 0.880]
CO0 = [0.757, 0.544, 0.265, 0.371, 0.581, 0.745, 0.719, 0.659, 0.564, 0.565, 0.771, 0.822,
       0.764, 0.610, 0.236, 0.261, 0.146, 0.451, 0.466, 0.502, 0.505, 0.709, 0.852, 0.900]


def test_24_ring_with_3_neighbours_has_7_51_35_rows() -> None:
    rows = AssessmentRows.from_ring(SonardConfig().sensors.ring())
    assert rows.pair_count == 24 * 4  # the 4 × 24 matrix of 7.3
    assert set(rows.ms.tolist()) == {7}
    assert set(rows.mn_all.tolist()) == {51}
    assert set(rows.mn.tolist()) == {35}
    l1, l2, tf = rows.weights(with_model=True)
    assert np.allclose(l1, 7 / 42)
    assert np.allclose(l2, 35 / 42)
    assert np.allclose(tf, 1 / 42)  # eq. 7.6
    _, l2n, tfn = rows.weights(with_model=False)
    assert np.allclose(l2n, 1.0)
    assert np.allclose(tfn, 1 / 35)


def test_the_text_list_of_overlaps_of_sensor_i() -> None:
    """The overlaps the text lists for S_i (7.4), sensor 10 of the 24-ring."""
    ring = SonardConfig().sensors.ring()
    rows = AssessmentRows.from_ring(ring)
    i = 10
    pairs = zip(rows.pair_a.tolist(), rows.pair_b.tolist(), strict=True)
    name = dict(enumerate(pairs))
    mine = rows.ov_owner == i
    ov = zip(rows.ov_test[mine].tolist(), rows.ov_ref[mine].tolist(), strict=True)
    got = {(name[t], name[r]) for t, r in ov}

    def p(a: int, b: int) -> tuple[int, int]:
        return (min(i + a, i + b), max(i + a, i + b))

    direct = [p(d, d) for d in (-3, -2, -1, 1, 2, 3)]
    direct += [p(a, a + 1) for a in (-3, -2, -1, 0, 1, 2)]
    direct += [p(a, a + 2) for a in (-3, -2, -1, 0, 1)]
    direct += [p(a, a + 3) for a in (-3, -2, -1, 0)]
    m1 = [p(-3, -2), p(-2, -1), p(0, 1), p(1, 2), p(-3, -1), p(-2, 0), p(-1, 1), p(0, 2),
          p(-3, 0), p(-2, 1), p(-1, 2)]
    p1 = [p(-2, -1), p(-1, 0), p(1, 2), p(2, 3), p(-2, 0), p(-1, 1), p(0, 2), p(1, 3),
          p(-2, 1), p(-1, 2), p(0, 3)]
    m2 = [p(-3, -1), p(-1, 1), p(-3, 0), p(-2, 1)]
    p2 = [p(-1, 1), p(1, 3), p(-1, 2), p(0, 3)]
    want = {(p(0, 0), q) for q in direct} | {(p(-1, 0), q) for q in m1}
    want |= {(p(0, 1), q) for q in p1} | {(p(-2, 0), q) for q in m2} | {(p(0, 2), q) for q in p2}
    assert len(want) == 51
    assert got == want


def _body(mounts: list[tuple[float, float, float]], **kw: object) -> AssessmentRows:
    cfg = SensorsConfig(
        mount=[MountConfig(x_m=x, y_m=y, heading_deg=h) for x, y, h in mounts], **kw
    )
    return AssessmentRows.from_ring(cfg.ring())


def test_18_sensor_body_with_explicit_mounts() -> None:
    """18 mounts 20° apart on an ellipse-like body, 2 neighbours: derived by hand in units of
    20° (cone ±1.5): direct overlaps 4 direct + 4 first + 3 second crosses = 11, each first
    cross 4 (2 + 2), second crosses none → 19; independent 7 + 2 + 2 = 11; ms = 5."""
    mounts = [
        (0.5 * math.cos(math.radians(20 * k)), 0.3 * math.sin(math.radians(20 * k)), 20.0 * k)
        for k in range(18)
    ]
    rows = _body(mounts, neighbors=2, cone_deg=60.0)
    assert rows.count == 18
    assert set(rows.ms.tolist()) == {5}
    assert set(rows.mn_all.tolist()) == {19}
    assert set(rows.mn.tolist()) == {11}
    # an open row (a front bumper): the end sensors have fewer pairs and overlaps
    rows = _body(mounts, neighbors=2, cone_deg=60.0, closed=False)
    assert rows.ms.tolist()[:3] == [3, 4, 5]
    assert rows.ms.tolist()[-3:] == [5, 4, 3]
    assert rows.mn[0] < rows.mn[9] == 11
    l1, _, tf = rows.weights(True)
    assert tf[0] == pytest.approx(1.0 / (rows.ms[0] + rows.mn[0]))
    assert l1[0] == pytest.approx(rows.ms[0] / (rows.ms[0] + rows.mn[0]))


@pytest.mark.parametrize(("cs", "cn", "co"), [(CS0, CN0, CO0), (CS, CN, CO)])
def test_worked_example_of_7_5(cs: list[float], cn: list[float], co: list[float]) -> None:
    rows = AssessmentRows.from_ring(SonardConfig().sensors.ring())
    l1, l2, tf = rows.weights(with_model=True)
    got = l1 * np.array(cs) + l2 * np.array(cn)  # eq. 7.3
    assert np.allclose(got, co, atol=1.5e-3)  # printed to three decimals
    below = np.flatnonzero(got < tf)
    assert below.tolist() == ([] if cs is CS0 else [17])  # S18 (0-based 17) is faulty

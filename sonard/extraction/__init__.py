"""Straight line extraction from one cycle (dissertation chapter 4): PSC, TR and laser.

:func:`extract` builds the cycle's :class:`EchoSet` once and runs the requested extractors.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from sonard.config.extraction import ExtractionConfig
from sonard.cycles.model import Cycle
from sonard.extraction.echoes import EchoSet
from sonard.extraction.laser import extract_laser
from sonard.extraction.psc import extract_psc
from sonard.extraction.tr import extract_tr
from sonard.extraction.types import ExtractedLine
from sonard.geometry.ring import SensorRing

__all__ = ["EchoSet", "ExtractedLine", "extract", "echo_set", "tr_echo_set"]

KNOWN = ("psc", "tr", "laser")


def echo_set(
    cycle: Cycle,
    ring: SensorRing,
    cfg: ExtractionConfig,
    exclude: NDArray[np.bool_] | None = None,
    later_echoes: bool | None = None,
) -> EchoSet:
    """The echoes the sonar extractors use: first (or all) echoes (``cfg.later_echoes``
    unless ``later_echoes`` says), excluded and unfired sensors (``cycle.sensor_ok`` false)
    left out."""
    mask = np.zeros(ring.count, dtype=np.bool_)
    if exclude is not None:
        ex = np.asarray(exclude, dtype=np.bool_).reshape(-1)
        mask[: min(ex.shape[0], ring.count)] |= ex[: ring.count]
    ok = np.asarray(cycle.sensor_ok, dtype=np.bool_).reshape(-1)
    if ok.shape[0] == ring.count:
        mask |= ~ok
    later = cfg.later_echoes if later_echoes is None else later_echoes
    return EchoSet.from_cycle(cycle, ring, later, mask if mask.any() else None)


def tr_echo_set(
    cycle: Cycle,
    ring: SensorRing,
    cfg: ExtractionConfig,
    echoes: EchoSet,
    exclude: NDArray[np.bool_] | None = None,
) -> EchoSet:
    """TR's echoes: ``echoes``, or with every later echo when TR's second-echo pass wants
    them and the set holds first echoes only (docs/extraction-tr.md section 12)."""
    if not cfg.tr.second_echo_pass or cfg.later_echoes:
        return echoes
    return echo_set(cycle, ring, cfg, exclude, later_echoes=True)


def extract(
    cycle: Cycle,
    ring: SensorRing,
    cfg: ExtractionConfig,
    methods: Sequence[str] | None = None,
    exclude: NDArray[np.bool_] | None = None,
    timing: dict[str, float] | None = None,
) -> list[ExtractedLine]:
    """Lines of one cycle (robot frame) by each requested method, in the order requested.

    ``methods`` defaults to ``cfg.methods``; ``exclude`` marks faulty sensors whose echo paths
    are ignored. ``laser`` runs only when the cycle carries a scan. With ``timing`` the ms of
    each step go there: ``extract_echoes`` (the EchoSets: with TR's second-echo pass the set
    of every echo, the first echoes taken from it) and ``extract_<method>``.
    """
    wanted = tuple(cfg.methods if methods is None else methods)
    bad = [m for m in wanted if m not in KNOWN]
    if bad:
        raise ValueError(f"unknown extractor {bad[0]!r} (known: {', '.join(KNOWN)})")
    out: list[ExtractedLine] = []
    sonar = any(m in ("psc", "tr") for m in wanted)
    t0 = time.perf_counter()
    echoes = tr_echoes = None
    if sonar:
        if "tr" in wanted and cfg.tr.second_echo_pass and not cfg.later_echoes:
            # TR's set with every echo built once; the first echoes are its rank-0 rows
            tr_echoes = echo_set(cycle, ring, cfg, exclude, later_echoes=True)
            echoes = tr_echoes.first_only()
        else:
            echoes = echo_set(cycle, ring, cfg, exclude)
    if timing is not None and sonar:
        timing["extract_echoes"] = 1e3 * (time.perf_counter() - t0)
    for method in wanted:
        t0 = time.perf_counter()
        if method == "psc" and echoes is not None:
            out.extend(extract_psc(echoes, ring, cfg.psc))
        elif method == "tr" and echoes is not None:
            tr_set = tr_echoes if tr_echoes is not None else tr_echo_set(
                cycle, ring, cfg, echoes, exclude)
            out.extend(extract_tr(tr_set, ring, cfg.tr))
        elif method == "laser" and cycle.laser is not None:
            out.extend(extract_laser(cycle.laser, cfg.laser))
        else:
            continue
        if timing is not None:
            timing[f"extract_{method}"] = 1e3 * (time.perf_counter() - t0)
    return out

"""Fault events: what producers (link monitor, fault assessment, localization) report and the
fault protocol records (interfaces.md section 6 ``faults``)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

Severity = Literal["critical", "warning", "cleared"]
SEVERITIES = ("critical", "warning", "cleared")
# every kind a producer reports: link and board level (acquisition.link_monitor), the
# processing chain, the perceptual diagnosis (faults.diagnosis.KINDS)
LINK_KINDS = (
    "link_lost", "crc_storm", "truncation_storm", "sensor_not_ok", "supply_voltage",
    "dsp_overrun",
)
SENSOR_KINDS = ("dead", "covered", "hallucinating", "miscalibrated", "squinting", "intermittent")
KINDS = (*LINK_KINDS, "blind_sector", "localization_lost", *SENSOR_KINDS)


@dataclass(frozen=True, slots=True)
class FaultEvent:
    """One fault-protocol entry.

    ``kind`` names the condition (e.g. ``link_lost``, ``crc_storm``, ``sensor_not_ok``,
    ``blind_sector``, ``supply_voltage``, ``dsp_overrun``, ``localization_lost``); a
    ``cleared`` entry with the same kind (and sensors) ends it. ``evidence`` holds the figures
    that led to it (counts, rates, confidences; the diagnosis of a sensor fault as text).
    """

    t: float
    severity: Severity
    kind: str
    message: str
    sensors: tuple[int, ...] = ()
    evidence: Mapping[str, float | str] = field(default_factory=dict)

    def as_record(self) -> dict[str, object]:
        return {
            "t": self.t,
            "severity": self.severity,
            "kind": self.kind,
            "sensors": list(self.sensors),
            "message": self.message,
            "evidence": dict(self.evidence),
        }

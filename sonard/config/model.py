"""The whole configuration file: one pydantic model per TOML section."""

from __future__ import annotations

from pydantic import Field

from sonard.config.acquisition import AcquisitionConfig
from sonard.config.base import Section
from sonard.config.daemon import DaemonConfig, SerialConfig, ZenohConfig
from sonard.config.dualscan import DualScannerConfig
from sonard.config.extraction import ExtractionConfig
from sonard.config.faults import FaultsConfig
from sonard.config.importer import ImporterConfig
from sonard.config.inputs import InputsConfig
from sonard.config.localization import LocalizationConfig
from sonard.config.mapping import MappingConfig
from sonard.config.sensors import SensorsConfig
from sonard.config.sim import SimConfig


class SonardConfig(Section):
    sensors: SensorsConfig = Field(default_factory=SensorsConfig)
    daemon: DaemonConfig = Field(default_factory=DaemonConfig)
    serial: SerialConfig = Field(default_factory=SerialConfig)
    zenoh: ZenohConfig = Field(default_factory=ZenohConfig)
    acquisition: AcquisitionConfig = Field(default_factory=AcquisitionConfig)
    extraction: ExtractionConfig = Field(default_factory=ExtractionConfig)
    localization: LocalizationConfig = Field(default_factory=LocalizationConfig)
    mapping: MappingConfig = Field(default_factory=MappingConfig)
    faults: FaultsConfig = Field(default_factory=FaultsConfig)
    inputs: InputsConfig = Field(default_factory=InputsConfig)
    sim: SimConfig = Field(default_factory=SimConfig)
    dual_scanner: DualScannerConfig = Field(default_factory=DualScannerConfig,
                                            alias="dual-scanner")  # Song & Tang head
    importer: ImporterConfig = Field(default_factory=ImporterConfig)

"""``[dual-scanner]``: Song & Tang's dual ultrasonic scanner and camera (docs/song-tang.md)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Annotated

from pydantic import Field

from sonard.config.base import Section

if TYPE_CHECKING:  # the algorithm modules import the config package: imported lazily
    from sonard.dualscan.camera import Camera, EdgeRules
    from sonard.dualscan.geometry import DualScanner
    from sonard.dualscan.process import ScanSetup
    from sonard.dualscan.walls import WallRules


class DualScanCameraConfig(Section):
    """``[dual-scanner.camera]``: pinhole intrinsics (pixels), mounting and boundary detection."""

    width_px: Annotated[int, Field(ge=8)] = 320  # image width (pixels)
    height_px: Annotated[int, Field(ge=8)] = 120  # image height (pixels)
    fx_px: Annotated[float, Field(gt=0.0)] = 360.0  # focal length, columns
    fy_px: Annotated[float, Field(gt=0.0)] = 360.0  # focal length, rows
    cx_px: float = 159.5  # principal point column (pixel centres at integers)
    cy_px: float = 59.5  # principal point row = the scanner's plane (horizon)
    height_m: Annotated[float, Field(gt=0.0)] = 0.50  # above the floor
    every_steps: Annotated[int, Field(ge=1)] = 10  # one image every this many steps (sim)
    window_half_rows: Annotated[int, Field(ge=1)] = 12  # active window: cy ± this
    smooth_rows: Annotated[int, Field(ge=1)] = 5  # column-wise mean before sharpening
    sharpen: Annotated[float, Field(ge=0.0)] = 0.5  # k of the sharpening I − k ∇²I
    threshold_k: Annotated[float, Field(ge=0.0)] = 3.0  # dynamic threshold mean + k·std
    min_contrast: Annotated[float, Field(ge=0.0)] = 40.0  # floor of the threshold (Sobel)
    min_vertical: Annotated[float, Field(gt=0.0, le=1.0)] = 0.6  # share of window rows set
    match_tol_deg: Annotated[float, Field(gt=0.0)] = 0.6  # one edge in two images

    def model(self) -> Camera:
        from sonard.dualscan.camera import Camera

        return Camera(self.width_px, self.height_px, self.fx_px, self.fy_px, self.cx_px,
                      self.cy_px, self.height_m, self.every_steps)

    def rules(self) -> EdgeRules:
        from sonard.dualscan.camera import EdgeRules

        return EdgeRules(window_half_rows=self.window_half_rows, smooth_rows=self.smooth_rows,
                         sharpen=self.sharpen,
                         threshold_k=self.threshold_k, min_contrast=self.min_contrast,
                         min_vertical=self.min_vertical,
                         match_tol_rad=math.radians(self.match_tol_deg))


class DualScannerConfig(Section):
    """Keys of the dual scanner (Song & Tang section II) and its wall grouping."""

    separation_m: Annotated[float, Field(gt=0.0)] = 0.30  # S_d between the transducers
    beam_deg: Annotated[float, Field(gt=0.0, lt=90.0)] = 22.0  # β, full beam opening
    max_incidence_deg: Annotated[float, Field(gt=0.0, lt=90.0)] = 25.0  # α of constraint 3
    step_deg: Annotated[float, Field(gt=0.0, le=90.0)] = 1.8  # platform step
    range_min_m: Annotated[float, Field(ge=0.0)] = 0.30  # constraint 1
    range_max_m: Annotated[float, Field(gt=0.0)] = 10.0  # constraint 1
    sigma_range_m: Annotated[float, Field(gt=0.0)] = 0.005  # σ of d1, d2 (EDKF)
    sigma_angle_deg: Annotated[float, Field(ge=0.0)] = 0.0  # σ of the platform angle (EDKF)
    gate_m: Annotated[float, Field(gt=0.0)] = 0.05  # a reading joins a wall within this
    normal_tol_deg: Annotated[float, Field(gt=0.0)] = 15.0  # … and its normal within this
    gate_sigma: Annotated[float, Field(gt=0.0)] = 3.0  # … or within this many σ of the reading
    max_skip: Annotated[int, Field(ge=0)] = 3  # steps a wall may skip
    min_readings: Annotated[int, Field(ge=2)] = 10  # fewer: no wall (18° at 1.8°)
    max_chi2: Annotated[float, Field(gt=0.0)] = 6.0  # readings disagreeing more: no wall
    camera: DualScanCameraConfig = Field(default_factory=DualScanCameraConfig)

    def scanner(self) -> DualScanner:
        from sonard.dualscan.geometry import DualScanner

        return DualScanner(
            separation_m=self.separation_m, beam_rad=math.radians(self.beam_deg),
            max_incidence_rad=math.radians(self.max_incidence_deg),
            step_rad=math.radians(self.step_deg), range_min_m=self.range_min_m,
            range_max_m=self.range_max_m, sigma_range_m=self.sigma_range_m,
            sigma_angle_rad=math.radians(self.sigma_angle_deg))

    def setup(self) -> ScanSetup:
        """The processing chain's parameters."""
        from sonard.dualscan.process import ScanSetup

        return ScanSetup(self.scanner(), self.wall_rules(), self.camera.model(),
                         self.camera.rules())

    def wall_rules(self) -> WallRules:
        from sonard.dualscan.walls import WallRules

        return WallRules(gate_m=self.gate_m, normal_tol_rad=math.radians(self.normal_tol_deg),
                         gate_sigma=self.gate_sigma, max_skip=self.max_skip,
                         min_readings=self.min_readings, max_chi2=self.max_chi2)

"""``[extraction]``: PSC, TR and laser line extraction (dissertation 4.2, 4.3)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from sonard.config.base import Section


class PSCConfig(Section):
    """Parameter space clustering (4.3.1); defaults from the text where it gives them.

    The θ axis spans the full circle (−π, π], so its cell is 2π / ``theta_bins``
    (0.0628 rad for the text's 100 cells); ρ spans [0, ``rho_bins`` · ``rho_step_m``).
    ``threshold`` (not given numerically in the text) is on the low-pass filtered grid B,
    whose filter has unit DC gain, so it reads as "votes per cell, locally averaged".
    """

    points_per_arc: Annotated[int, Field(ge=2)] = 11  # np
    rho_bins: Annotated[int, Field(ge=4)] = 100  # ρ cells of the grid
    theta_bins: Annotated[int, Field(ge=4)] = 100  # θ cells over (−π, π]
    rho_step_m: Annotated[float, Field(gt=0.0)] = 0.03  # ρ cell size (m)
    fir_size: Annotated[int, Field(ge=1)] = 11  # odd: zero phase about the centre cell
    fir_cutoff: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.2  # fc / fN (eq. 4.13)
    threshold: Annotated[float, Field(gt=0.0)] = 0.8  # cluster level on grid B (votes/cell)
    min_paths: Annotated[int, Field(ge=1)] = 3  # distinct echo paths a cluster needs
    weighting: Literal["none", "occupancy"] = "occupancy"  # centre: plain or B-weighted mean
    max_residual_m: Annotated[float, Field(ge=0.0)] = 0.02  # median path misfit; 0 = off
    # ... or more for a cluster whose members span L along the line: up to L · tan(this),
    # the misfit that turns the line by this angle (docs/extraction-psc.md item 15); 0 = off
    max_residual_deg: Annotated[float, Field(ge=0.0, lt=45.0)] = 3.0  # or span · tan(this) (deg)
    refine_rounds: Annotated[int, Field(ge=0)] = 2  # centre again without misfitting echoes
    split_rounds: Annotated[int, Field(ge=0)] = 3  # re-threshold a misfitting cluster
    split_factor: Annotated[float, Field(gt=1.0)] = 1.5  # threshold × this per round
    corner_radius_m: Annotated[float, Field(ge=0.0)] = 0.1  # drop corner phantoms; 0 = keep
    corner_one_wall: bool = True  # also phantoms of corners with only one wall extracted
    # The reported (ρ, θ) covariance: "spread" = eq. 4.17, the scatter of the cluster's points
    # (σθ ≈ 0.1–0.25 rad); "centre" = that scatter / the number of echoes in the cluster, the
    # uncertainty of the centre (what an EKF's measurement noise R should be).
    # "fit" = σ² (JᵀJ)⁻¹ of the member-echo fit (fit_lines; the cluster's "spread" when unfitted).
    covariance: Literal["spread", "centre", "fit"] = "spread"  # eq. 4.17, 4.17 / echoes, or fit
    # The cluster centre fitted to its member echoes' tangency conditions (Gauss–Newton from
    # the centre; docs/extraction-psc.md item 14): the centre of gravity is biased when the
    # paths hearing a wall are not symmetric about its normal. 0 = the text's centre.
    fit_rounds: Annotated[int, Field(ge=0)] = 2  # Gauss–Newton steps per fit; 0 = off (the text)
    fit_gate_m: Annotated[float, Field(gt=0.0)] = 0.1  # member's path misfit to the centre (m)
    fit_sigma_m: Annotated[float, Field(gt=0.0)] = 0.007  # path noise σ of one echo (m)
    fit_sigma_rel: Annotated[float, Field(ge=0.0)] = 0.0  # ... plus this fraction of the path
    fit_prior_deg: Annotated[float, Field(ge=0.0)] = 0.0  # σ of the centre's θ as a prior; 0 = none
    fit_reject_k: Annotated[float, Field(gt=0.0)] = 3.0  # member misfit to the fit, in σ
    fit_keep_k: Annotated[float, Field(ge=0.0)] = 2.0  # fitted θ within this many σθ: centre's θ
    fit_max_sigma_deg: Annotated[float, Field(gt=0.0)] = 2.0  # σθ of the fit above: centre's θ
    fit_max_deg: Annotated[float, Field(gt=0.0)] = 15.0  # largest θ move from the centre (deg)
    fit_max_rho_m: Annotated[float, Field(gt=0.0)] = 0.05  # largest ρ move from the centre (m)

    @model_validator(mode="after")
    def _odd_filter(self) -> PSCConfig:
        if self.fir_size % 2 == 0:
            raise ValueError(f"fir_size: {self.fir_size} is even; a zero-phase FIR needs odd")
        return self


class TRConfig(Section):
    """Tangential regression (4.3.2): solver, window of n ≥ 6 echoes (heuristic of the text,
    a line needs n ≥ 3), RMSE < 0.02 m; ``range_sigma_min_m`` floors the residual σ used for
    the (ρ, θ) covariance (noise-free windows would otherwise claim zero uncertainty)."""

    solver: Literal["exact", "approximate", "1d"] = "exact"  # Lagrangian, relaxed normal or 1-D
    min_window: Annotated[int, Field(ge=3)] = 6  # fewest echoes in a window
    rmse_max_m: Annotated[float, Field(gt=0.0)] = 0.02  # largest window fit RMSE (m)
    range_sigma_min_m: Annotated[float, Field(gt=0.0)] = 0.005  # floor of the residual σ (m)
    # The ordered list: "sensor" = real and virtual sensors (the paths (a, b) and (b, a)
    # share one virtual sensor; both readings are fitted, the window grows by a sensor);
    # "path" = one entry per echo path.
    window_unit: Literal["sensor", "path"] = "sensor"  # list entry: (virtual) sensor or path
    # Distinct (virtual) sensor positions a window needs besides min_window readings: two
    # readings of one virtual sensor add no leverage on θ (docs/extraction-tr.md).
    min_sensors: Annotated[int, Field(ge=1)] = 5  # distinct (virtual) sensors per window
    # Reciprocity check: a cross reading (a, b) enters the list only with its reverse (b, a)
    # within this many metres of it (4.3.2: both should be identical); 0 = every reading.
    reciprocity_m: Annotated[float, Field(ge=0.0)] = 0.02  # |r(a,b) − r(b,a)|; 0 = off
    # ... plus this fraction of the range (range noise grows with the path)
    reciprocity_rel: Annotated[float, Field(ge=0.0)] = 0.01  # |r(a,b) − r(b,a)| per metre of range
    # Validity (b) with this tolerance: the fitted perpendicular may lie this far outside a
    # member's detection domain (the fitted θ is uncertain by a few degrees).
    domain_tol_deg: Annotated[float, Field(ge=0.0)] = 2.0  # validity (b) tolerance
    # Corner phantoms dropped after extraction as in PSC (both rules); 0 = keep them.
    corner_radius_m: Annotated[float, Field(ge=0.0)] = 0.1  # drop corner phantoms (m); 0 = keep
    # Exact solver: when the least-F tangent fails validity, try the other local minimum of F,
    # the one nearest the members' domains (the far-side tangent of a nearly straight row of
    # sensors can win under range noise; docs/extraction-tr.md section 6).
    valid_side: bool = True  # use the valid-side local minimum of F
    # A found line is fitted again without the readings whose residual exceeds this many
    # robust σ (MAD; at least range_sigma_min_m) and 2 · rmse_max_m: test (a) dilutes one
    # far-off reading in a long window (stacked cycles; docs/extraction-tr.md section 11).
    outlier_k: Annotated[float, Field(ge=0.0)] = 4.0  # outlier residual in robust σ; 0 = off
    # With later echoes in the echo set (extraction.later_echoes): a second list of each
    # path's second echo where the first is used or hides one (docs/extraction-tr.md 12).
    second_echo_pass: bool = True  # TR over second echoes too (needs later_echoes)


class LaserLinesConfig(Section):
    """Laser split-and-merge (4.2).

    ``transitions_deg``: bearings (robot frame) where one scanner's field ends and the other's
    begins (two antipodal scanners: 0 and 180); empty for a single 360° scanner. A segment
    whose first and last samples lie on either side of one, each within
    ``transition_tol_deg`` of it, is a pseudo segment.
    """

    rmse_max_m: Annotated[float, Field(gt=0.0)] = 0.02  # split: largest line fit RMSE (m)
    pseudo_rho_m: Annotated[float, Field(ge=0.0)] = 0.4  # ρ below this (m): pseudo segment
    range_sigma_m: Annotated[float, Field(gt=0.0)] = 0.01  # beam range σ for the covariance (m)
    transitions_deg: list[float] = Field(default_factory=list)  # bearings where scanners meet (deg)
    transition_tol_deg: Annotated[float, Field(ge=0.0)] = 3.0  # "coincide with" a limit angle
    min_points: Annotated[int, Field(ge=2)] = 2  # a group this small is still a line
    # A group never spans beams without return, nor consecutive samples farther apart than
    # max(gap_min_m, gap_factor · r · Δφ) (r the larger range, Δφ the beam spacing).
    gap_min_m: Annotated[float, Field(gt=0.0)] = 0.2  # break: gap > max(this, …)
    gap_factor: Annotated[float, Field(gt=1.0)] = 5.0  # … this · r · Δφ)
    gap_beams: Annotated[int, Field(ge=1)] = 2  # this many missing beams in a row break a run
    # Model error of a real line beyond the range noise (walls not flat, mixed pixels, scanner
    # bias), independent of its point count: σ across the line at its midpoint and σ of its
    # direction, added to the covariance (docs/real-data.md); 0 = the range noise alone.
    line_sigma_m: Annotated[float, Field(ge=0.0)] = 0.0  # σ across the line at its midpoint
    line_sigma_theta_rad: Annotated[float, Field(ge=0.0)] = 0.0  # σ of its direction


Method = Literal["psc", "tr", "laser"]


def _default_methods() -> list[Method]:
    return ["psc", "tr"]


class ExtractionConfig(Section):
    """``methods``: the extractors run each cycle; ``later_echoes``: use all echoes of a path,
    not only the first."""

    methods: list[Method] = Field(default_factory=_default_methods)  # extractors run each cycle
    later_echoes: bool = False  # use all echoes of a path, not only the first
    psc: PSCConfig = Field(default_factory=PSCConfig)
    tr: TRConfig = Field(default_factory=TRConfig)
    laser: LaserLinesConfig = Field(default_factory=LaserLinesConfig)

"""``[faults]``: sensor fault assessment and the fault protocol (dissertation chapter 7).

docs/faults.md explains the method; the text's figures (α, tf) are published as defined, the
decision keys below are where sonard goes beyond the text (decide on evidence).
"""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

from sonard.config.base import Section


class FaultsConfig(Section):
    enabled: bool = True  # perceptual assessment (7.3–7.5); board and link checks always run
    alpha_m: Annotated[float, Field(gt=0.0)] = 0.1  # f(x) = exp(−(x/α)²), 7.3
    # tf of 7.5 as published; unset: 1/(ms + mn) from the geometry's row counts (1/42)
    threshold: Annotated[float, Field(ge=0.0, le=1.0)] | None = None  # tf (7.5); unset: 1/(ms + mn)
    blind_sector_max: Annotated[int, Field(ge=1)] = 2  # wider blind sectors are critical
    arc_points: Annotated[int, Field(ge=2, le=64)] = 11  # np line elements per arc (7.4)
    sigma_rho_m: Annotated[float, Field(gt=0.0)] = 0.02  # σρ of a line element (eq. 7.2)
    consistency_m: Annotated[float, Field(gt=0.0)] = 0.15  # both directions agree (7.3)
    # --- decisions on evidence (beyond the text, docs/faults.md) ---
    agree_m: Annotated[float, Field(gt=0.0)] = 0.12  # a row agrees when |difference| ≤ this
    p_healthy: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.1  # P(a pair's verdict is bad | healthy)
    p_faulty: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.9  # P(a pair's verdict is bad | faulty)
    cycle_llr_max: Annotated[float, Field(gt=0.0)] = 4.0  # evidence of one cycle is capped
    cusum_drift: Annotated[float, Field(ge=0.0)] = 0.5  # subtracted per cycle (CUSUM reference)
    declare_llr: Annotated[float, Field(gt=0.0)] = 9.0  # CUSUM level that declares a fault
    clear_llr: Annotated[float, Field(gt=0.0)] = 12.0  # sustained recovery that reintegrates
    # the decisions' time base: the text's 250 ms measurement cycle. A faster ring (40 Hz)
    # still gets its confidences every cycle, but its evidence only from cycles this far
    # apart (all cycles counts — declare in 3, covered in 2, windows — are of this period;
    # consecutive 25 ms cycles see the same geometry and are not independent evidence)
    evidence_period_s: Annotated[float, Field(ge=0.0)] = 0.25  # 0: every cycle is evidence
    expect_max_m: Annotated[float, Field(gt=0.0)] = 1.85  # a missing echo counts nearer (map)
    expect_max_slam_m: Annotated[float, Field(gt=0.0)] = 1.2  # … with a SLAM / laser model
    sure_margin_deg: Annotated[float, Field(ge=0.0, lt=15.0)] = 4.0  # cone narrowed by 2× (missing)
    # what a healthy sensor *may* hear is no evidence against it: the echoes of a cone widened
    # by 2 × sure_margin_deg, and the diffuse returns of walls as rough as this amplitude
    # (the simulator's rough-wall model at rough_gain × speckle; 0: none)
    may_rough_gain: Annotated[float, Field(ge=0.0)] = 0.3  # a wall's diffuse return, max amp.
    # … and a firing-group member's first echo heard on a path (crosstalk, 3.2)
    may_crosstalk: bool = True  # crosstalk in a firing group may be heard
    # … and in three cycles on end (the squint search): the speckle changes as the robot
    # moves, so a diffuse return is heard steadily only at about its mean amplitude
    may_rough_gain_steady: Annotated[float, Field(ge=0.0)] = 0.1  # … steadily (squint search)
    # a map built from the sonar itself (SLAM) or the laser lines as evidence against a sensor
    # (off: on the real SCITOS ring it declared healthy sensors in 57 % of the first cycles;
    # the model then only confirms sensors)
    slam_model_evidence: bool = False  # a self-built model may also fault a sensor
    # a sensor silent on every pair is judged against the sonar lines the other sensors
    # extracted this cycle (neighbourhood geometry, 7.4 beyond the text: works with SLAM and
    # without a model); lines need this many supporting paths from >= 2 other sensors
    neighbour_model: bool = True  # a silent sensor's expected echoes from its neighbours' lines
    neighbour_min_paths: Annotated[int, Field(ge=2)] = 4  # supporting paths of such a line
    neighbour_expect_max_m: Annotated[float, Field(gt=0.0)] = 1.5  # a missing echo counts nearer
    neighbour_memory: Annotated[int, Field(ge=0, le=5)] = 3  # earlier cycles' lines kept (moved)
    neighbour_shrink_m: Annotated[float, Field(ge=0.0)] = 0.05  # lines shortened (pessimistic)
    # the gap signature (model-free): a sensor silent on every pair while both its periphery
    # neighbours hear one plane directly (distances within gap_tol_m, nearer than gap_max_m):
    # such a plane faces it well inside its cone; its direct and first cross pairs miss it
    gap_evidence: bool = True  # a silent sensor between two neighbours hearing one plane
    gap_max_m: Annotated[float, Field(gt=0.0)] = 1.6  # … both neighbours' echoes nearer
    gap_tol_m: Annotated[float, Field(gt=0.0)] = 0.06  # … and this close to each other
    # … but a sensor that heard nothing at all on any pair misses the echoes such a model
    # predicts where an independent pair confirms it (a dead sensor under SLAM)
    slam_quiet_evidence: bool = True  # a self-built model's missing echoes fault a silent sensor
    # … what must be heard there: its segments as bare planes (its corners are where built
    # segments meet, not necessarily walls), shortened at both ends (uncertain end points)
    slam_shrink_m: Annotated[float, Field(ge=0.0)] = 0.15  # SLAM segments shortened (missing)
    # the prior map is a model only at a pose known this well (1 σ of the estimate): a
    # robot that barely matches walls (16 direct-only sonars) has the map's walls a cone's
    # width off, and a healthy sensor hearing one was declared hallucinating
    model_heading_sigma_deg: Annotated[float, Field(gt=0.0)] = 5.0  # prior map: heading 1 σ
    model_position_sigma_m: Annotated[float, Field(gt=0.0)] = 0.3  # … and position 1 σ
    min_rows: Annotated[int, Field(ge=1)] = 2  # informative pairs for a cycle's verdict
    # a silent sensor's cross pair silent both ways where an echo is expected (its partner
    # hearing this cycle): P(that | healthy) — both directions lost (a dropout each) —
    # per pair, uncapped, a verdict by itself
    silent_cross_p_healthy: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.005  # P(silent pair | ok)
    intermittent_window: Annotated[int, Field(ge=2)] = 12  # cycles looked back on
    intermittent_bad: Annotated[int, Field(ge=1)] = 4  # strongly bad cycles among them
    # covered: a direct echo this near, constant within covered_spread_m over
    # covered_cycles cycles, while its cross pairs to the first neighbours are silent
    covered_max_m: Annotated[float, Field(gt=0.0)] = 0.26  # a blocked membrane rings nearer
    covered_spread_m: Annotated[float, Field(gt=0.0)] = 0.03  # … at a constant distance
    covered_cycles: Annotated[int, Field(ge=1)] = 2  # cycles of that signature that declare
    # squint: test sensors that disagree with a confirmed prior map for 3 cycles against
    # turned cones (one simulation per offset, at most one sensor per cycle)
    squint_search: bool = True  # declare squinting sensors found by the heading search
    squint_heading_sigma_deg: Annotated[float, Field(gt=0.0)] = 1.5  # … only at a heading σ ≤
    # … also search a sensor the confirmed map disagrees with in each of those cycles where
    # an agreeing overlap made the pair good (a turned cone hears a wall its neighbours hear)
    squint_model_trigger: bool = True  # the map's outvoted disagreement starts the search too
    # hallucinating (beyond the text): both directions of a cross pair hear the same echoes
    # (reciprocity, within consistency_m); a sensor whose received directions hold echoes the
    # other directions lack is tested sequentially (Bernoulli per compared pair, CUSUM to
    # declare_llr); an echo heard on the pair in the previous cycle within this is real
    reciprocity: bool = True  # declare hallucinating sensors on the reciprocity test
    recip_persist_m: Annotated[float, Field(ge=0.0)] = 0.2  # … previous cycle's echo: real
    recip_p_healthy: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.05  # P(extra | healthy), pair
    recip_p_faulty: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.5  # P(extra | hallucinating)
    # miscalibrated (beyond the text): the first echoes of a cross pair both ways differ by
    # a ratio (received / sent) off by more than scale_dev on pairs with >= 2 partners within
    # scale_window cycles; Bernoulli per compared pair, CUSUM to declare_llr
    scale_test: bool = True  # declare miscalibrated sensors on the time-base test
    scale_dev: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.1  # |ratio − 1| beyond this is off
    scale_window: Annotated[int, Field(ge=1, le=20)] = 4  # cycles for the second partner
    scale_p_healthy: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.05  # P(off | healthy), pair
    scale_p_faulty: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.8  # P(off | miscalibrated)
    path_availability_min: Annotated[float, Field(ge=0.0, le=1.0)] = 0.02  # heard less: ignored

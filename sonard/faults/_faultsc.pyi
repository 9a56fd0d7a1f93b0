"""The compiled numeric parts of the fault assessment (``_faultsc.c``): arrays are C-contiguous
numpy arrays."""

import numpy as np
from numpy.typing import NDArray

_F = NDArray[np.float64]
_I = NDArray[np.int64]
_B = NDArray[np.bool_]

def within(
    x: float, y: float, p1: _F, p2: _F, corners: _F, corner_segments: _I, radius: float,
    keep_out: _B, corner_keep_out: _B, /,
) -> int: ...
def delta_rho(
    dist: _F, u_ref: _I, u_test: _I, dc: _F, theta_term: _F, row_u: _I, row_flip: _B,
    scale: float, ordered: bool, out: _F, /,
) -> None: ...
def matched(
    rows: int, echoes: int, others: int, x: _F, y: _F, tol: float, out: _B, /,
) -> None: ...
def segment_distance(x: float, y: float, p1: _F, p2: _F, out: _F, /) -> None: ...
def supporters(paths: object, n: int, /) -> list[int]: ...
def none_of(columns: int, flags: _B, others: _I, out: _B, /) -> None: ...
def max_of(columns: int, values: _F, others: _I, fill: float, out: _F, /) -> None: ...
def any_by(index: _I, value: _B, out: _B, /) -> None: ...
def quiet(
    n: int, pair_a: _I, pair_b: _I, status: _I, distance: _F, dmax_eps: float, out: _B, /,
) -> None: ...
def gap(
    heard: _B, distance: _F, direct_pair: _I, quiet: _B, model_quiet: _B | None, sensor: _I,
    left: _I, right: _I, outer_l: _I, outer_r: _I, gap_max: float, gap_tol: float,
    tol3: float, out: _B, /,
) -> None: ...
def lengths(
    rows: int, echoes: int, tx: _I, rx: _I, tof: _F, index: _I, factor: float,
    first_only: bool, out: _F, listened_out: _B, /,
) -> None: ...
def verdicts(
    n: int, nop: int, columns: int, flags: int, op: _I, src: _I, cats: _I, others: _I,
    declared: _B, corr_nb: _B, quiet_nb: _B, owner_op: _I, quiet_op: _B, lost_op: _B,
    gap_op: _B, excused_le: _B, excused_x: _B, ni_out: _I, nb_out: _I, cats_out: _I,
    nbm_out: _I, dis_out: _I, keep_out: _B, verdict_out: _I, /,
) -> None: ...
def tracker(
    n: int, k: int, window_len: int, keep: int, flags: int,
    scalars: tuple[float, float, float, float, float, float, float, float, float],
    s: _F, r: _F, h: _F, m: _F, declared: _B, window: NDArray[np.int8], ep_cats: _I,
    ep_cycles: _I, ep_assessed: _I, ep_dead_like: _I, ep_direct: _F, ep_ratios: _F,
    ep_n_direct: _I, ep_n_ratios: _I, by_window: _B, by_cover: _B, by_recip: _B,
    by_scale: _B, cov_run: _I, cov_d: _F, h_llr_out: _F, llr: _F, informative: _I,
    need: _I, bad: _I, categories: _I, own_heard: _B, own_expected: _B, direct_d: _F,
    ratios: _F, covered: _B, covered_hold: _B | None, covered_start: _B | None,
    recip_pairs: _I | None, recip_extra: _I | None, m_llr: _F, /,
) -> tuple[list[int], list[int]]: ...
def sensor_llr(
    n: int, min_rows: int, scalars: tuple[float, float, float, float], verdict_op: _I,
    op_cross: _B, st_op: _I, avail_op: _B, quiet: _B, owner_op: _I, op_partner: _I,
    own_heard: _B, ni: _I, nb: _I, nb_model: _I, llr_out: _F, need_out: _I, nbx_out: _I, /,
) -> None: ...
def ratios(
    n: int, length_ab: _F, length_ba: _F, x_pair: _I, x_owner: _I, x_owner_is_b: _B,
    x_partner: _I, declared: _B, out: _F, /,
) -> None: ...
def pair_readings(
    length: _F, listened: _B, pair_ab: _I, pair_ba: _I, half_separation: _F, consistency: float,
    range_max: float, distance_out: _F, status_out: _I, la_out: _F, lb_out: _F, /,
) -> None: ...
def step1(
    sp: _I, heard: _B, status: _I, distance: _F, sim: _F, sure: _F | None, dmax_eps: float,
    agree: float, expect_max: float, complete: bool, cat_out: _I, exp_out: _B, heard_out: _B, /,
) -> None: ...
def step2(
    heard: _B, status: _I, distance: _F, sim: _F | None, dmax_eps: float, agree: float,
    memory: int, complete: bool, agreed_age: _I, agreed_d: _F, rows_test: _I, rows_ref: _I,
    nb_x: _F, avail_nb: _B, lately_out: _B, cat_out: _I, corr_out: _B, quiet_out: _B, /,
) -> bool: ...
def recip(
    pairs: int, echoes: int, paths: int, sensors: int, tol: float, persist: float,
    has_prev: bool, lengths: _F, listened: _B, prev: _F | None, declared: _B, ab: _I, ba: _I,
    a: _I, b: _I, na_out: _B, nb_out: _B, not_ua_out: _B, not_ub_out: _B, comp_a_out: _B,
    comp_b_out: _B, pairs_out: _I, extra_out: _I, /,
) -> None: ...
def time_base(
    pairs: int, echoes: int, paths: int, sensors: int, tol: float, dev: float, lengths: _F,
    declared: _B, ab: _I, ba: _I, a: _I, b: _I, pairs_out: _I, ratio_out: _F, /,
) -> None: ...
def conf_rows(
    pairs: int, rows: int, alpha: float, has_sim: bool, status: _I, distance: _F,
    sim: _F | None, sim_pair: _I, dist_out: _F, sim_x_out: _F | None, arg_out: _F | None, /,
) -> None: ...
def conf_nb(
    pairs: int, rows: int, alpha: float, status: _I, nb: _F, rows_test: _I, rows_ref: _I,
    valid_out: _B, nb_x_out: _F, arg_out: _F, /,
) -> None: ...
def conf_sums(
    sensors: int, sim_rows: int, nb_rows: int, has_sim: bool, sim_x: _F | None, es: _F | None,
    sim_owner: _I, ms: _I, valid: _B, en: _F, rows_owner: _I, mn: _I, l1: _F, l2: _F,
    cs_out: _F | None, cn_out: _F, co_out: _F, /,
) -> None: ...
def err_code(
    rows: int, pairs: int, paths: int, speed_of_sound: float, dmax: float, agree: float,
    sim_pair: _I, sim_owner: _I, pair_b: _I, length_ab: _F, length_ba: _F, recv: _I,
    half_separation: _F, sim_path: _F, is_err: _B, got_out: _F, /,
) -> None: ...

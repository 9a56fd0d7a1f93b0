"""The simulated sensing system: echoes, odometry and laser along a scenario's path."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sonard.config.model import SonardConfig
from sonard.cycles.model import SUPPLY_OK, Cycle, LaserScan
from sonard.errors import ConfigError
from sonard.geometry.pose import Pose2
from sonard.geometry.sound import speed_of_sound
from sonard.sim.acoustics import PathEchoes, Radiation, simulate_echoes
from sonard.sim.faults import FaultSet
from sonard.sim.laser import laser_scan
from sonard.sim.multipath import Multipath
from sonard.sim.noise import EchoNoise
from sonard.sim.odometry import Odometry, OdometryModel
from sonard.sim.scenarios import DrivePath, Scenario, load_scenario
from sonard.sim.schedule import FiringSchedule

# "static", "locations", "drive" or the name of one of the scenario's drives (paths.drives)
PathKind = str


@dataclass(frozen=True, slots=True)
class SimCycle:
    cycle: Cycle  # what the board would report (odom and laser attached)
    truth: Pose2  # true robot pose at the cycle start (group 0 firing)
    odom: Pose2
    echoes: PathEchoes  # the noise-free, fault-free geometry of this cycle
    laser: LaserScan | None = None


class Simulator:
    """Cycles of a scenario; call :meth:`cycle` with increasing ``seq`` (odometry integrates).

    ``path``: ``static`` (``pose`` or the scenario start), ``locations`` (the scenario's
    locations, ``cycles_per_location`` cycles each, staying at the last), ``drive`` (the
    continuous drive, one cycle every ``daemon.cycle_period_s``; each firing group fires
    from the pose at its own firing time) or the name of another drive of the scenario
    (``paths.drives``, e.g. ``tour``; ``scenario.path_names`` lists them). A scenario without
    a drive falls back from ``drive`` to ``locations``, without locations to ``static``; an
    unknown name is a ConfigError.
    """

    def __init__(
        self,
        config: SonardConfig,
        scenario: Scenario | str | None = None,
        noise: bool | None = None,
        faults: FaultSet | None = None,
        seed: int | None = None,
        *,
        path: PathKind | None = None,
        pose: Pose2 | None = None,
        laser: bool = False,
        cycles_per_location: int | None = None,
    ) -> None:
        sim = config.sim
        self.config = config
        self.scenario = (
            scenario if isinstance(scenario, Scenario) else load_scenario(scenario or sim.scenario)
        )
        self.noise_on = sim.noise if noise is None else noise
        try:
            n = config.sensors.sensor_count
            self.faults = faults if faults is not None else FaultSet.parse(sim.faults, n)
        except ValueError as e:
            raise ConfigError("[sim]", "sim.faults", str(e)) from None
        self.seed = sim.seed if seed is None else seed
        self.path: PathKind = path or ("static" if pose is not None else sim.path)
        if self.path == "drive" and self.scenario.drive is None:
            self.path = "locations" if self.scenario.locations else "static"
        if self.path == "locations" and not self.scenario.locations:
            self.path = "static"
        self.drive: DrivePath | None = None
        if self.path not in ("static", "locations"):
            self.drive = self.scenario.drive_named(self.path)
            if self.drive is None:
                raise ConfigError(
                    "[sim]", "sim.path",
                    f"scenario {self.scenario.name} has no path {self.path!r} "
                    f"(known: {', '.join(self.scenario.path_names)})",
                )
        self.static_pose = pose or self.scenario.start
        self.cycles_per_location = cycles_per_location or sim.cycles_per_location
        self.with_laser = laser
        self.ring = config.sensors.ring()
        self.true_ring = self.faults.true_ring(self.ring)
        self.schedule = FiringSchedule.for_ring(self.ring)
        self.period = config.daemon.cycle_period_s
        self.c = self.ring.speed_of_sound
        self.radiation = Radiation.for_cone(0.5 * self.ring.cone, sim.cone_edge_db)
        self.echo_noise = EchoNoise(
            sim.tof_sigma_us, sim.dropout_prob, sim.spurious_prob,
            min_tof_us=2.0 * self.ring.range_min / self.c * 1e6,
            max_tof_us=2.0 * self.ring.range_max / self.c * 1e6,
            range_sigma_m=sim.range_sigma_m, range_sigma_rel=sim.range_sigma_rel,
            speed_m_per_us=self.c * 1e-6,
        )
        # issue 14's harsh effects (sonard.sim.multipath; all off by default): a per-run air
        # temperature error (the times of flight follow the true c(T0 + ΔT), the board and the
        # extraction assume the configured c(T0)), ghosts, rough returns, group crosstalk
        self.multipath = Multipath(sim.ghost_gain, sim.rough_gain, sim.crosstalk_prob)
        self.temperature_offset_k = 0.0
        self.c_air = self.c
        if self.noise_on and sim.temperature_offset_max_k > 0.0:
            self.temperature_offset_k = float(np.random.default_rng([self.seed, 0x7E3]).uniform(
                -sim.temperature_offset_max_k, sim.temperature_offset_max_k))
            self.c_air = speed_of_sound(config.sensors.temperature_c + self.temperature_offset_k)
        model = OdometryModel(
            sim.odom_trans_scale, sim.odom_rot_scale, sim.odom_heading_bias_rad_per_m,
            sim.odom_trans_sigma if self.noise_on else 0.0,
            sim.odom_rot_sigma if self.noise_on else 0.0,
        )
        self._odo_rng = np.random.default_rng([self.seed, 0x0D0])
        self.odometry = Odometry(model, self.pose_at(0.0), self._odo_rng)

    def pose_at(self, t: float) -> Pose2:
        """True robot pose at time t (s after the first cycle)."""
        if self.drive is not None:
            return self.drive.pose_at(t)
        if self.path == "locations":
            k = int(round(t / self.period)) // self.cycles_per_location
            return self.scenario.locations[min(k, len(self.scenario.locations) - 1)]
        return self.static_pose

    def sensor_poses(self, t0: float) -> np.ndarray:
        """(N, 3) robot pose at each sensor's firing time in the cycle starting at t0."""
        if self.drive is None:
            return np.broadcast_to(self.pose_at(t0).as_array(), (self.ring.count, 3)).copy()
        offs = self.schedule.fire_offsets_s()
        per_group = {
            g: self.pose_at(t0 + g * self.schedule.slot_s).as_array()
            for g in range(self.schedule.groups)
        }
        return np.array([per_group[int(round(o / self.schedule.slot_s))] for o in offs])

    def cycle(self, seq: int) -> SimCycle:
        t = seq * self.period
        truth = self.pose_at(t)
        poses = self.sensor_poses(t)
        geo = simulate_echoes(
            self.true_ring, self.scenario.environment, poses,
            radiation=self.radiation, pulse_us=self.config.sim.pulse_us,
        )
        rng = np.random.default_rng([self.seed, seq])
        if self.noise_on and self.multipath.active:
            # its own stream: the draws of the noise below are those without these effects
            length = self.multipath.apply(
                self.true_ring, self.scenario.environment, poses, geo,
                self.schedule.group_of(), self.radiation, self.config.sim.pulse_us,
                np.random.default_rng([self.seed, seq, 0x14]),
            )
            tof = length / self.c_air * 1e6
        else:
            tof = geo.tof_us(self.c_air)  # tof = L / c (c_air is c unless the air is off)
        if self.true_ring.paths.count != self.ring.paths.count or not np.array_equal(
            self.true_ring.paths.tx, self.ring.paths.tx
        ):
            # a squinting sensor's cones may overlap other neighbours than configured: the
            # board listens on the configured paths; one whose cones no longer meet is silent
            ids = self.true_ring.paths.lookup(self.ring.paths.tx, self.ring.paths.rx)
            full = np.full((self.ring.paths.count, tof.shape[1]), np.nan)
            full[ids >= 0] = tof[ids[ids >= 0]]
            tof = full
        paths = self.ring.paths
        ok = np.ones(self.ring.count, dtype=np.bool_)
        tof, ok = self.faults.apply(
            paths.tx, paths.rx, tof, ok, rng, max_tof_us=self.echo_noise.max_tof_us
        )
        if self.noise_on:
            tof = self.echo_noise.apply(tof, rng)
        odom = self.odometry.update(truth)
        scan = None
        if self.with_laser:
            sim = self.config.sim
            scan = laser_scan(
                self.scenario.environment, truth, max_range=sim.laser_max_range_m,
                sigma=sim.laser_sigma_m if self.noise_on else 0.0, rng=rng,
            )
        cyc = Cycle(
            seq=seq, t=t, tx=paths.tx.copy(), rx=paths.rx.copy(), tof_us=tof, sensor_ok=ok,
            odom=odom, laser=scan, board_time_us=round(t * 1e6), flags=SUPPLY_OK,
        )
        return SimCycle(cyc, truth, odom, geo, scan)

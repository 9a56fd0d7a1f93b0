"""``[sim]``: the simulator and DSP board emulator (docs/simulation.md)."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field, field_validator

from sonard.config.base import Section


class SimConfig(Section):
    scenario: str = "office"  # name in config/scenarios/ or a scenario file path
    path: str = "drive"  # static, locations, drive or a named drive of the scenario (tour)
    cycles_per_location: Annotated[int, Field(ge=1)] = 1  # cycles at each location
    seed: int = 1  # random seed of the simulation
    noise: bool = True  # apply the noise below; false = noise-free
    # injected faults, as for --fault: "SENSOR:KIND[:PARAM]" or "link:KIND[:PARAM]"
    faults: list[str] = Field(default_factory=list)  # injected faults, as --fault
    # echo model
    cone_edge_db: Annotated[float, Field(lt=0.0)] = -3.0  # one-way piston level at the cone edge
    pulse_us: Annotated[float, Field(ge=0.0)] = 300.0  # echoes closer than this merge (3.3)
    # noise (switched off with noise = false / --noise off)
    tof_sigma_us: Annotated[float, Field(ge=0.0)] = 20.0  # time-of-flight jitter σ (µs)
    # range noise of the acoustic path, σ = range_sigma_m + range_sigma_rel · path (m); 0 = off.
    # The benches' harsh level: 0.003 + 0.004 · path (sonard.sim.noise.HARSH)
    range_sigma_m: Annotated[float, Field(ge=0.0)] = 0.0  # path noise σ, constant part (m)
    range_sigma_rel: Annotated[float, Field(ge=0.0)] = 0.0  # path noise σ per m of path
    # issue 14's harsh effects (sonard.sim.multipath, docs/simulation.md section 2); 0 = off.
    # Air temperature error: drawn once per run in ±this (K); the times of flight follow the
    # true speed of sound, the ring assumes sensors.temperature_c
    temperature_offset_max_k: Annotated[float, Field(ge=0.0)] = 0.0  # air temperature error (K)
    # two-bounce (specular second-order) ghosts: amplitude factor of the image-source limit
    ghost_gain: Annotated[float, Field(ge=0.0)] = 0.0  # two-bounce ghost amplitude; 0 = off
    # diffuse returns of walls beyond the specular condition: amplitude of a rough wall
    rough_gain: Annotated[float, Field(ge=0.0)] = 0.0  # rough-surface return amplitude; 0 = off
    # a path also hears a firing-group neighbour's echo (per path and cycle)
    crosstalk_prob: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0  # group crosstalk (0–1)
    dropout_prob: Annotated[float, Field(ge=0.0, le=1.0)] = 0.02  # share of echoes lost (0–1)
    spurious_prob: Annotated[float, Field(ge=0.0, le=1.0)] = 0.01  # paths given a false echo (0–1)
    laser_sigma_m: Annotated[float, Field(ge=0.0)] = 0.01  # simulated laser range σ (m)
    laser_max_range_m: Annotated[float, Field(gt=0.0)] = 20.0  # simulated laser max range (m)
    # odometry drift (always applied; noise adds the random part)
    odom_trans_scale: float = 0.01  # distance scale error (share)
    odom_rot_scale: float = 0.01  # rotation scale error (share)
    odom_heading_bias_rad_per_m: float = 0.005  # heading drift (rad per m travelled)
    odom_trans_sigma: Annotated[float, Field(ge=0.0)] = 0.005  # random distance σ (m per √m)
    odom_rot_sigma: Annotated[float, Field(ge=0.0)] = 0.005  # random rotation σ (rad per √rad)

    @field_validator("faults")
    @classmethod
    def _faults(cls, v: list[str]) -> list[str]:
        from sonard.sim.faults import FaultSet  # pure; imported late to keep config light

        FaultSet.parse(v)  # ValueError names the bad entry
        return v

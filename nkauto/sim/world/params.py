"""Physics constants of the world that a mission file does not set.

The mission's :class:`~nkauto.mission.model.WorldModel` says *what* the world is (terrain, soils,
rocks, rover size); these say *how* the simplified physics behaves. Defaults are chosen for a
Nanokhod-class rover (2.5 kg, 5 mm/s) and are documented in ``docs/world.md``.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class WorldParams:
    # Track-soil contact
    lateral_friction_ratio: float = 0.7  # lateral (skid) friction / longitudinal traction
    contact_length_ratio: float = 0.8  # track contact length / rover length (scrub torque arm)
    shear_slip_k: float = 0.1  # load slip = k*rho/max(1-rho, k), rho = traction used / available
    load_filter_tau_s: float = 0.5  # low-pass of rho feeding the load slip
    rolling_resistance: float = 0.02  # motion resistance / normal load on firm soil
    bulldoze_per_m: float = 20.0  # extra resistance / normal load per metre of sinkage
    sinkage_decay_per_m: float = 0.1  # sinkage lost per metre of track travel outside sinking soil
    # Payload cab resting on a rock (or, when sunk deeper than the clearance, on the soil)
    cab_friction: float = 0.6  # cab-on-rock friction coefficient
    cab_load_max: float = 0.85  # largest share of the weight the cab can take off the tracks
    cab_height_ramp_m: float = 0.01  # rock height above clearance at which the cab takes the full share
    cab_depth_ramp_m: float = 0.01  # overlap depth (plan view) at which the cab takes the full share
    cab_length_ratio: float = 0.9  # cab length / rover length
    cab_lever_m: float = 0.08  # payload-cab lever length: raising the levers by a lifts the cab by this x sin(a)
    slip_velocity_floor_m_s: float = 1e-5  # sliding velocity below which friction is taken as rigid
    # Solver
    solver_iterations: int = 8  # projected Gauss-Seidel iterations per step (early exit)
    solver_tol_m_s: float = 1e-9  # velocity change below which the solver stops
    contact_friction: float = 0.4  # pymunk friction of rover against rocks and lander
    rest_fast_path: bool = True  # a parked rover's steps only advance the clock (same results)
    # Bookkeeping
    terrain_update_m: float = 0.01  # re-sample soil and attitude after this much motion
    terrain_update_rad: float = 0.02  # ... or this much rotation
    stuck_window_s: float = 5.0
    stuck_min_command_m: float = 0.002  # commanded track travel in the window to judge progress
    stuck_progress_ratio: float = 0.1  # achieved / commanded travel below which the rover is stuck
    # Tether
    tether_decimation_m: float = 0.04
    tether_reel_back_m: float = 0.01
    tether_reel_lateral_m: float = 0.03
    tether_stiffness: float = 0.2  # fraction of a budget overshoot pulled back per step

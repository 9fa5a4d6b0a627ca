"""The fault-propagation law: extrapolate a fault's tendency to rate its severity.

A heading-rate error ``w_err`` (rad/s, from a track asymmetry) or a lateral drift ``v_lat``
(m/s, from slip on a side slope) makes the cross-track error grow, while the rover drives
``s`` metres at speed ``v``, as

    e(s) = v_lat * s / v  +  w_err * s**2 / (2 v)

(small angles, before the trajectory control reacts). The severity is that predicted error
over the remaining distance, in units of the off-track margin: 1 means the fault alone
would carry the rover to the margin before the segment ends.
"""
from __future__ import annotations


def cross_track_growth(distance_m: float, speed_m_s: float, omega_err: float = 0.0, v_lat: float = 0.0) -> float:
    """Predicted |cross-track error| (m) after ``distance_m`` at ``speed_m_s``."""
    if speed_m_s <= 0.0 or distance_m <= 0.0:
        return 0.0
    t = distance_m / speed_m_s
    return abs(v_lat * t) + abs(0.5 * omega_err * t * t * speed_m_s)


def severity(distance_m: float, speed_m_s: float, margin_m: float, omega_err: float = 0.0,
             v_lat: float = 0.0) -> float:
    """Propagated error over the remaining ``distance_m`` divided by ``margin_m``."""
    return cross_track_growth(distance_m, speed_m_s, omega_err, v_lat) / max(margin_m, 1e-9)

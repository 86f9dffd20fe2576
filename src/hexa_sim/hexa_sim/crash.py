"""Crash detection: the conditions that end a run and report CRASH with its time.

Checked after every tick, in this order:
  * NaN / Inf in the state (or MuJoCo's own instability reset),
  * tilt past ``max_tilt_deg``: cos(tilt) = R_33 = 1 - 2 (q_x^2 + q_y^2),
  * divergence: |p| > max_distance, |v| > max_speed, |omega| > max_angular_rate,
  * ground hit after take-off: once the feet have been ``takeoff_clearance`` above the
    ground, a ground contact of the frame's core, or of the feet with a downward speed
    above ``max_touchdown_speed``, is a crash (a gentle landing is not).
"""
from __future__ import annotations

import math


class CrashDetector:
    def __init__(self, p, gear_height: float, vehicle_geom_ids, foot_geom_ids, ground_geom_id: int):
        self.p = p
        self.cos_max_tilt = math.cos(math.radians(p.max_tilt_deg))
        self.max_dist2 = p.max_distance ** 2
        self.max_speed2 = p.max_speed ** 2
        self.max_rate2 = p.max_angular_rate ** 2
        self.takeoff_z = gear_height + p.takeoff_clearance
        self.vehicle_geoms = frozenset(int(g) for g in vehicle_geom_ids)
        self.foot_geoms = frozenset(int(g) for g in foot_geom_ids)
        self.ground = int(ground_geom_id)
        self.airborne_once = False
        self._vz_prev = 0.0   # vertical speed one tick ago (before the contact's first impulse)

    def reset(self, start_z: float) -> None:
        self.airborne_once = start_z > self.takeoff_z
        self._vz_prev = 0.0

    def check(self, qpos_list, qvel_list, data) -> str | None:
        """Reason string if crashed, else None.  qpos/qvel: the vehicle's 7 / 6 values as lists."""
        x, y, z, qw, qx, qy, qz = qpos_list
        vx, vy, vz, wx, wy, wz = qvel_list
        d2 = x * x + y * y + z * z
        v2 = vx * vx + vy * vy + vz * vz
        w2 = wx * wx + wy * wy + wz * wz
        if not math.isfinite(d2 + v2 + w2 + qw + qx + qy + qz):
            return "non-finite state (NaN/Inf)"
        if 1.0 - 2.0 * (qx * qx + qy * qy) < self.cos_max_tilt:
            return f"tilt beyond {self.p.max_tilt_deg:g} deg"
        if d2 > self.max_dist2:
            return f"divergence: distance {math.sqrt(d2):.1f} m > {self.p.max_distance:g} m"
        if v2 > self.max_speed2:
            return f"divergence: speed {math.sqrt(v2):.1f} m/s > {self.p.max_speed:g} m/s"
        if w2 > self.max_rate2:
            return f"divergence: angular rate {math.sqrt(w2):.1f} rad/s > {self.p.max_angular_rate:g} rad/s"
        if not self.airborne_once:
            if z > self.takeoff_z and data.ncon == 0:
                self.airborne_once = True
            return None
        vz_impact, self._vz_prev = min(vz, self._vz_prev), vz
        ncon = data.ncon
        if ncon:
            contact = data.contact
            g1, g2 = contact.geom1, contact.geom2
            for c in range(ncon):
                a, b = int(g1[c]), int(g2[c])
                other = b if a == self.ground else a if b == self.ground else -1
                if other in self.vehicle_geoms:
                    if other not in self.foot_geoms:
                        return "ground hit (frame) after take-off"
                    if -vz_impact > self.p.max_touchdown_speed:
                        return f"ground hit at {-vz_impact:.2f} m/s > {self.p.max_touchdown_speed:g} m/s after take-off"
        return None


__all__ = ["CrashDetector"]

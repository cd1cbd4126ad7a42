"""The ISO 3888-1 double lane change: its cone layout, its reference path and its coast-down speed."""
from __future__ import annotations

import math

import numpy as np

from vehicle_models.linear import MIN_SPEED
from diagbench.simulation.maneuver_base import SPEED_FIELD, Maneuver
from diagbench.simulation.reference_path import DS, ReferencePath
from diagbench.core.errors import ConfigError
from diagbench.core.schema import Field

__all__ = ["DoubleLaneChange", "COAST_FLOOR"]


def _smoothstep5(u):
    """Quintic 0 -> 1 with zero slope and curvature at both ends: values, d/du, d2/du2."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10 - 15 * u + 6 * u**2), 30 * u**2 * (1 - u) ** 2, 60 * u * (1 - u) * (1 - 2 * u)


#: the lane-change coast-down stops at this share of the entry speed (the driver keeps the car rolling)
COAST_FLOOR = 0.5


class DoubleLaneChange(Maneuver):
    """ISO 3888-1:1999 double lane change, to the LEFT first.

    Cone lanes from the body width w: section 1 (15 m, width 1.1 w + 0.25), section 2 (30 m),
    section 3 (25 m, width 1.2 w + 0.25), section 4 (25 m), section 5 (15 m, width 1.3 w + 0.25),
    then 15 m more.  ``lateral_offset`` is the distance between the right-hand cone lines of
    sections 1 and 3 (section 3 lies to the left, +Y); the right-hand lines of sections 1 and 5
    coincide (Y = -(1.1 w + 0.25)/2; section 1 is centred on Y = 0).  The entry gate is at
    X = ``run_up``.  Speed is constant up to the entry gate and then falls at ``decel`` (throttle
    released, as ISO 3888-1 prescribes) down to :data:`COAST_FLOOR` times the entry speed, where
    the driver keeps the car rolling (a long run or a low entry speed never coasts to a stop).  The reference path is the lane centreline; each lane
    change is a quintic (curvature-continuous, zero curvature at its ends) across section 2
    (resp. 4), started before and ended after it so that at the gate edges the path is off the
    lane centre by ``cut`` times the lane's clearance ``(lane width - w)/2`` (``cut = 0``: the
    transitions span exactly sections 2 and 4; inside the coned sections the path is closer to
    the centre than at their edges).  With w = 1.84 m and the defaults the path needs peaks of 5.6 and
    6.6 m/s^2 at a constant 85 km/h (7.8 and 9.2 m/s^2 at 100 km/h) in the two lane changes
    (``v^2 kappa``; with the default ``decel`` the speed, and so these, are lower).

    Parameters
    ----------
    params, vehicle, base_dir, where
        As for :class:`~diagbench.simulation.maneuver_base.Maneuver` (``vehicle`` is required:
        its body width sets the cones).
    """

    kind = "double_lane_change"
    closed_loop = True
    SECTIONS = (15.0, 30.0, 25.0, 25.0, 15.0, 15.0)
    FIELDS = {
        "speed": SPEED_FIELD,
        "lateral_offset": Field("length", default=3.5, positive=True,
                                doc="right cone line of section 3 left of that of section 1 [m]"),
        "run_up": Field("length", default=None, minimum=0.0, maximum=1000.0,
                        doc="straight before the entry gate [m]; 1 s of travel"),
        "decel": Field("acceleration", default=0.5, minimum=0.0, maximum=10.0,
                       doc="speed drop after the entry gate [m/s^2]"),
        "cut": Field("dimensionless", default=0.5, minimum=0.0, maximum=1.0,
                     doc="share of each lane's clearance (width - w)/2 the path uses at the gate edges"),
    }

    def _setup(self):
        if self.vehicle is None:
            raise ConfigError(f"{self.where}: double_lane_change needs the vehicle (its body width sets the cones)")
        p = self.params
        if p["run_up"] is None:
            p["run_up"] = self.v0 * 1.0
        w = float(self.vehicle.body_width)
        x0 = p["run_up"]
        edges = x0 + np.concatenate([[0.0], np.cumsum(self.SECTIONS)])
        widths = (1.1 * w + 0.25, 1.2 * w + 0.25, 1.3 * w + 0.25)
        y_r1 = -0.5 * widths[0]
        rights = (y_r1, y_r1 + p["lateral_offset"], y_r1)
        centres = [r + 0.5 * wd for r, wd in zip(rights, widths)]
        self.gate_x = edges
        gates, cones = [], []
        for j, (sec, wd, yr) in enumerate(zip((0, 2, 4), widths, rights)):
            xa, xb = edges[sec], edges[sec + 1]
            gates.append({"name": f"section {sec + 1}", "x_start": float(xa), "x_end": float(xb),
                          "y_right": float(yr), "y_left": float(yr + wd)})
            xs = np.linspace(xa, xb, int(math.ceil((xb - xa) / 3.0)) + 1)
            cones += [(x, yr) for x in xs] + [(x, yr + wd) for x in xs]
        self.exit_x = edges[-1]
        length = edges[-1] + 200.0  # then the path continues straight (ReferencePath.at)
        x = np.arange(0.0, length + DS / 2, DS)
        y, dy, ddy = np.full_like(x, centres[0]), np.zeros_like(x), np.zeros_like(x)
        clear = [0.5 * (wd - w) * p["cut"] for wd in widths]
        table_u = np.linspace(0.0, 0.5, 2001)
        table_f = _smoothstep5(table_u)[0]
        self.transitions = []
        for j, (xa, xb) in enumerate(((edges[1], edges[2]), (edges[3], edges[4]))):
            ya, yb = centres[j], centres[j + 1]
            u1, u2 = (np.interp(c / abs(yb - ya), table_f, table_u) for c in clear[j:j + 2])
            span = (xb - xa) / (1.0 - u1 - u2)
            xa, xb = xa - u1 * span, xb + u2 * span
            self.transitions.append((float(xa), float(xb)))
            f, df, ddf = _smoothstep5((x - xa) / span)
            mask = x >= xa
            y = np.where(mask, ya + (yb - ya) * f, y)
            dy = np.where(mask, dy + (yb - ya) * df / span, dy)
            ddy = np.where(mask, ddy + (yb - ya) * ddf / span**2, ddy)
        self.centres = tuple(centres)
        self.path = ReferencePath.from_lateral(x, y, dy, ddy, cones=cones, gates=gates, vehicle_width=w)

    @property
    def t_gate(self) -> float:
        """Time at which the entry gate is passed [s]."""
        return self.params["run_up"] / self.v0

    @property
    def floor(self) -> float:
        """Lowest speed of the coast-down [m/s]: :data:`COAST_FLOOR` of the entry speed."""
        return max(MIN_SPEED, COAST_FLOOR * self.v0)

    def speed(self, t):
        t = np.asarray(t, dtype=float)
        return np.maximum(self.v0 - self.params["decel"] * np.maximum(t - self.t_gate, 0.0), self.floor)

    def acceleration(self, t):
        t = np.asarray(t, dtype=float)
        on = (t > self.t_gate) & (self.speed(t) > self.floor)
        return np.where(on, -self.params["decel"], 0.0)

    @property
    def default_duration(self) -> float:
        """Time to pass the end of the layout (exit + 15 m), plus 1 s."""
        d, a, v, vf = self.exit_x - self.params["run_up"], self.params["decel"], self.v0, self.floor
        if a == 0:
            tau = d / v
        elif v**2 - 2 * a * d >= vf**2:
            tau = (v - math.sqrt(v**2 - 2 * a * d)) / a
        else:  # reaches the speed floor first
            t1 = (v - vf) / a
            tau = t1 + (d - (v * t1 - 0.5 * a * t1**2)) / vf
        return self.t_gate + tau + 1.0

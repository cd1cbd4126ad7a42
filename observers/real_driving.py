"""What the robust filters add on measured logs (``diagnosis.robust.real_driving``): their constants.

:class:`observers.ekf.EKFBank` reads them.  Real driving holds what a simulation leaves out:
a steer zero offset, the road's bank and crown, a_x through the manoeuvre, and values the
filters' model cannot reach (more grip than the model, a drift at the limit).  The input-bias
states follow the first three; the guards (a Huber update, the restart of a diverged filter, the
distrust of one that cannot explain its own sensor) keep the fourth from driving a filter into a
spin its model then holds.  None of them can hide a sensor fault from the signature table: a
fault on sensor ``j`` is named from ``j``'s residuals against the two filters that do not use ``j``.
"""
from __future__ import annotations

import numpy as np

__all__ = ["BIAS_STATES", "BIAS_OBSERVERS", "BIAS_DEFAULTS", "CALIBRATED_OFFSET_STD", "HUBER", "NIS_GATE",
           "NIS_WINDOW", "NIS_HOLD", "DIVERGED_SLIP", "AX_FILTER"]

#: The input-bias states of real driving (``robust.real_driving``): a steer zero offset [rad] (the tyres
#: see ``steer - offset``) and the road's lateral gravity component [m/s^2] (bank and crown: it drives
#: ``v_y'`` and the body-fixed accelerometer does not read it).
BIAS_STATES = ("steer_offset", "bank")
#: prior 1-sigma [rad] of the steer-offset state when the vehicle's effects hold a calibrated ``steer_offset``: with
#: the wide prior the a_y observer can trade the offset for a turn and read a bank on the straight as a yaw rate
CALIBRATED_OFFSET_STD = np.radians(0.1)
#: the observers that estimate each: the a_y and yaw-rate sensors see a steer offset in the steady state, a roll-rate
#: sensor does not (a steady turn has no roll rate: the state would stay at its prior and widen that observer's
#: limits); only the accelerometer tells the road's gravity from a steer offset (a free bank state in a rate
#: observer would move its a_y estimate by g sin(bank))
BIAS_OBSERVERS = {"steer_offset": ("ay", "yaw_rate"), "bank": ("ay",)}
#: their prior 1-sigma and random-walk density (SI, per sqrt(s)) when not set
BIAS_DEFAULTS = {"steer_offset": (0.0175, 3.5e-4), "bank": (0.3, 0.05)}
#: Real driving: an innovation beyond this many of its standard deviations is weighted down to it (a Huber
#: update), so a measurement the model cannot reach (beyond its friction limit) does not drive a filter into a
#: spin; a fault is still seen, by the residuals of the other observers (which do not use that sensor)
HUBER = 3.0
#: Real driving: a filter whose normalised innovation squared, averaged over NIS_WINDOW [s], exceeds NIS_GATE
#: does not judge the other sensors (its estimates' std is infinite) until NIS_HOLD [s] after
NIS_GATE, NIS_WINDOW, NIS_HOLD = 25.0, 0.1, 0.5
#: Real driving: a filter whose body slip angle exceeds this [rad] has diverged and is restarted
DIVERGED_SLIP = np.radians(15.0)
#: Time constant [s] of the causal low pass on the speed's derivative (the filters' a_x)
AX_FILTER = 0.1

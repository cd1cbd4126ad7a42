"""The catalogue of shipped effects, registered in catalogue order (the order of :data:`CATALOGUE`).

Each class is an :class:`~vehicle_models.effects.registry.Effect` registered
under its ``name`` in :data:`~vehicle_models.effects.registry.EFFECTS`;
:func:`~vehicle_models.effects.registry.effects_of` sorts by this order and
``explain`` tries its candidates in it.  The classes live by what they act on:
:mod:`vehicle_models.effects.steering` (the steer path),
:mod:`vehicle_models.effects.chassis` (tyres and body) and
:mod:`vehicle_models.effects.sensors` (the measurement chain).
"""
from __future__ import annotations

from vehicle_models.effects.chassis import (
    CorneringStiffnessScale, LongitudinalLoadTransfer, RollBumpStop, TireRelaxation, TireSaturation,
)
from vehicle_models.effects.registry import register
from vehicle_models.effects.sensors import (
    AccelHeight, AccelLeverArm, ImuMisalignment, RollGravity, SensorBias, SensorDelay, SteerOffset,
)
from vehicle_models.effects.steering import SteeringCompliance, SteeringDeadTime, SteeringLag

__all__ = ["CATALOGUE"]

#: the shipped effect classes in catalogue order (registered in this order below)
CATALOGUE = (
    SteeringDeadTime, SteeringLag, TireSaturation, TireRelaxation, AccelLeverArm, RollGravity, AccelHeight,
    SensorBias, SensorDelay, SteeringCompliance, CorneringStiffnessScale, SteerOffset, ImuMisalignment,
    LongitudinalLoadTransfer, RollBumpStop,
)
for _cls in CATALOGUE:
    register(_cls)

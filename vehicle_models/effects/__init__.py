"""The catalogue of model effects: named, parameterised extensions of the 3-DOF model.

A vehicle file lists its effects in an ``effects:`` mapping, e.g.
``effects: {steering_dead_time: {dead_time: 0.08}, roll_gravity: {}}``.
Each effect is one class registered by name in :data:`EFFECTS` with a
parameter schema (:class:`ParamSpec`, also the search box for ``explain``) and
up to four hooks, all optional:

``vehicle(v)``
    change vehicle parameters (``cornering_stiffness_scale``, ``tire_saturation``).
``input_delay()``
    a pure delay of the steer input [s] (exact shift in simulations; Padé
    state in the observers).
``input_offset()``
    a zero error of the steer sensor [rad] (subtracted from the measured steer
    before the steer path; ``AugmentedModel.input_offset`` for the observers).
``input_lag()``
    the time constant [s] of a first-order lag in series with the steer input
    (exact discretisation in simulations; one filter state in the observers).
``relaxation_length()``
    a tyre relaxation length [m] (two lagged-slip states in the plant and the
    observers).
``output_terms(model)``
    add to the output rows ``C``, ``D`` or the constant output offset (linear form).
``nonlinear_output(sig)``
    the same measurement-chain change on simulated signals.
``output_delays()``
    per-sensor latency [s] of the measurement chain (exact shift in
    simulations; a Padé state on that sensor's output row in the observers,
    which the other observers leave unobserved at its own fast pole).

:class:`EffectChain` collects a vehicle's effects and answers, for each stage
of the pipeline, what they do there (the steer path, the plant, the sensors,
the observer model), so that the simulation and the validation model ask the
chain instead of testing effect types.  The dynamic blocks themselves (dead
time, lag, Padé, ZOH) are those of :mod:`vehicle_models.lti`.

``tire_relaxation`` changes the body model itself (two lagged slip states)
and ``tire_saturation`` switches to the nonlinear plant (flagged
``nonlinear`` on its class).  See :func:`augmented_matrices` for how the linear ones reach
the observers.  Writing a new effect: subclass :class:`Effect`, set ``name``,
``params`` and ``doc``, implement the hooks you need, decorate with
:func:`register`.

The code lives in :mod:`vehicle_models.effects.registry` (the registry and the
hooks), :mod:`vehicle_models.effects.catalogue` (the shipped effects, in
catalogue order; the classes in :mod:`~vehicle_models.effects.steering`,
:mod:`~vehicle_models.effects.chassis` and :mod:`~vehicle_models.effects.sensors`),
:mod:`vehicle_models.effects.chain` (:class:`EffectChain`) and
:mod:`vehicle_models.statespace` (:class:`AugmentedModel`); this module
re-exports the registry, the chain and the model.
"""
from __future__ import annotations

from vehicle_models.effects.registry import EFFECTS, Effect, ParamSpec, effects_of, make_effect, register, validate_effects
from vehicle_models.effects import catalogue  # noqa: F401 - registers the shipped effects in EFFECTS
from vehicle_models.effects.chain import EffectChain, SteerPath, augmented_matrices
from vehicle_models.statespace import AugmentedModel

__all__ = [
    "ParamSpec", "Effect", "EFFECTS", "register", "make_effect", "validate_effects", "effects_of",
    "augmented_matrices", "AugmentedModel", "EffectChain", "SteerPath",
]

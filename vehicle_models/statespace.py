"""The linear model with effects as the observers use it: :class:`AugmentedModel`.

Built by :meth:`EffectChain.observer_model <vehicle_models.effects.chain.EffectChain.observer_model>`;
the effects' :meth:`~vehicle_models.effects.registry.Effect.output_terms` hooks complete it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["AugmentedModel"]


@dataclass
class AugmentedModel:
    """The linear model with effects: ``x' = A x + B delta``, ``y = C x + D delta + offset``.

    Parameters
    ----------
    A, B, C, D : arrays (..., n, n), (..., n, 1), (..., 3, n), (..., 3, 1)
        Batched over speed; outputs ``ay, yaw_rate, roll_rate``.
    offset : (3,) array
        Constant output offset (known sensor offsets).
    states : tuple of str
        The ``n`` state names.
    delay : float
        Steer dead time [s] left for an exact shift of the input (``pade=False``), else 0.
    output_delay : (3,) array
        Sensor latencies [s] left for an exact shift of the outputs (``pade=False``), else 0.
    output_states : dict
        Sensor -> index of the Padé state on its output row (``pade=True``): the
        observers of the *other* sensors cannot observe it and leave it at its pole.
    input_offset : float
        Known zero error of the steer sensor [rad] (``steer_offset``): the model's
        input is ``delta_meas - input_offset`` (subtract it from a measured steer
        before ``B``, ``D`` and the dead time).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    offset: np.ndarray
    states: tuple
    delay: float = 0.0
    output_delay: np.ndarray = field(default_factory=lambda: np.zeros(3))
    output_states: dict = field(default_factory=dict)
    input_offset: float = 0.0

"""The linear model types: the interface :class:`StateSpaceModel` and the model with effects
:class:`AugmentedModel` (the plain 3-DOF model is :class:`~vehicle_models.linear.LinearModel`).

Both are ``x' = A x + B delta``, ``y = C x + D delta`` with the steer as the
one input and the sensors as outputs, discretised by :mod:`vehicle_models.lti`
(:meth:`StateSpaceModel.discretise`, :meth:`StateSpaceModel.discretise_foh`)
and exported to python-control (:meth:`StateSpaceModel.to_statespace`).
:class:`AugmentedModel` is built by :meth:`EffectChain.observer_model
<vehicle_models.effects.chain.EffectChain.observer_model>`; the effects'
:meth:`~vehicle_models.effects.registry.Effect.output_terms` hooks complete it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from diagbench.core.errors import ConfigError
from diagbench.core.signals import SENSORS
from vehicle_models.lti import discretise, discretise_foh

__all__ = ["StateSpaceModel", "AugmentedModel"]


class StateSpaceModel:
    """The interface of the linear models: ``x' = A x + B delta``, ``y = C x + D delta``.

    A subclass has the matrices ``A, B, C, D`` (a leading batch axis allowed,
    e.g. over speed) and the state names ``states``; the input is the
    road-wheel angle ``steer`` [rad], the outputs are the sensors
    :data:`~diagbench.core.signals.SENSORS`.
    """

    #: the input's name
    input_names = ("steer",)
    #: the outputs' names
    output_names = SENSORS

    def discretise(self, dt: float):
        """The exact zero-order-hold discretisation (:func:`vehicle_models.lti.discretise`).

        Parameters
        ----------
        dt : float
            Sample time [s] (> 0).

        Returns
        -------
        Ad : (..., n, n) array
        Bd : (..., n, 1) array
        """
        return discretise(self.A, self.B, dt)

    def discretise_foh(self, dt: float):
        """The exact first-order-hold discretisation (:func:`vehicle_models.lti.discretise_foh`).

        Parameters
        ----------
        dt : float
            Sample time [s] (> 0).

        Returns
        -------
        Ad : (..., n, n) array
        B0, B1 : (..., n, 1) arrays
            Weights of the input at the start and at the end of each step.
        """
        return discretise_foh(self.A, self.B, dt)

    def to_statespace(self, name: str | None = None):
        """The model as a labelled :class:`control.StateSpace` (one model: no batch axis).

        Needs the optional ``control`` package (python-control).  What is not
        a state-space term is not exported: a constant output offset, or a
        dead time left for an exact shift (refused: build the model with
        Padé states instead).

        Parameters
        ----------
        name : str, optional
            The system's name.

        Returns
        -------
        control.StateSpace
            Input ``steer``, outputs :attr:`output_names`, states ``states``.

        Raises
        ------
        ConfigError
            For a batch of models, or a dead time the matrices do not hold.
        """
        import control

        if np.ndim(self.A) != 2:
            raise ConfigError(f"to_statespace: one model expected, got a batch of shape {np.shape(self.A)[:-2]}")
        if self._shifts():
            raise ConfigError("to_statespace: the model leaves a dead time for an exact shift; build it with "
                              "Padé states (pade=True) to export it")
        return control.ss(self.A, self.B, self.C, self.D, inputs=list(self.input_names),
                          outputs=list(self.output_names), states=list(self.states), name=name)

    def _shifts(self) -> bool:
        """Whether the model leaves a dead time outside its matrices (none here)."""
        return False


@dataclass
class AugmentedModel(StateSpaceModel):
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

    def _shifts(self) -> bool:
        """Whether a steer dead time or a sensor latency is left for an exact shift."""
        return bool(self.delay) or bool(np.any(np.asarray(self.output_delay) != 0))

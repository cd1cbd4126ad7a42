"""One run's plant parameters as the compiled loop reads them: :data:`KernelParams`.

Both sides of the compiled loop import it: :mod:`vehicle_models.kernel.loop`
packs a plant's parameters in this order, :mod:`vehicle_models.kernel.compiled`
reads them by these names.
"""
from __future__ import annotations

from collections import namedtuple
from dataclasses import fields

from vehicle_models.plant_params import PlantParams

__all__ = ["KernelParams"]

#: one run's parameters in the kernel: the scalar fields of :class:`~vehicle_models.plant_params.PlantParams`
KernelParams = namedtuple("KernelParams", [f.name for f in fields(PlantParams)
                                           if f.name not in ("wheel_fz0", "wheel_c", "tyre")])
KernelParams.__doc__ = (
    "One run's plant parameters in the compiled loop: the scalar fields of PlantParams, in its order.\n\n"
    "Parameters\n----------\n" + ", ".join(KernelParams._fields) + " : float\n"
    "    As in :class:`~vehicle_models.plant_params.PlantParams` (one run's value).\n")

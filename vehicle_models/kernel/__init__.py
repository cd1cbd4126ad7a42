"""The compiled plant loop: the loop and its numpy fallback (:mod:`vehicle_models.kernel.loop`), the numba
entry points (:mod:`vehicle_models.kernel.compiled`), the right-hand side (:mod:`vehicle_models.kernel.rhs`)
and the steering path (:mod:`vehicle_models.kernel.steer`)."""

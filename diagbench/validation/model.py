"""Re-export of :mod:`vehicle_models.response` (the model a measurement is compared with)."""
from vehicle_models.response import OUT, simulate_model, simulate_models

__all__ = ["simulate_models", "simulate_model", "OUT"]

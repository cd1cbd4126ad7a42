"""Vehicle physics: parameters, linear 3-DOF model, nonlinear plant, tyres, actuators."""
from vehicle_models.params import VehicleParams, TyreParams, SteeringParams, SensorSpec, load_vehicle, shipped_vehicles

__all__ = ["VehicleParams", "TyreParams", "SteeringParams", "SensorSpec", "load_vehicle", "shipped_vehicles"]

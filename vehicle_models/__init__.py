"""Vehicle physics: parameters, linear 3-DOF model, nonlinear plant, tyres, actuators."""
from vehicle_models.component_params import SensorSpec, SteeringParams, TyreParams
from vehicle_models.params import VehicleParams, load_vehicle, shipped_vehicles

__all__ = ["VehicleParams", "TyreParams", "SteeringParams", "SensorSpec", "load_vehicle", "shipped_vehicles"]

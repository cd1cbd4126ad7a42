"""Observer design (pole placement, observability, speed scheduling) and the observer bank."""
from observers.bank import DEFAULT_POLES, OBSERVER_BANKS, SENSORS, ObserverBank, bank_from_config, vehicle_modes
from observers.design import (ObservabilityReport, check_observable, check_poles, discrete_observer_gain, discretise,
                     observability_report, place_observer_gain)
from observers.schedule import ScheduledObserver, build_scheduled_observer, interpolate, speed_grid

__all__ = [
    "DEFAULT_POLES", "OBSERVER_BANKS", "SENSORS", "ObserverBank", "bank_from_config", "vehicle_modes",
    "ObservabilityReport", "check_observable", "check_poles", "discrete_observer_gain", "discretise",
    "observability_report", "place_observer_gain",
    "ScheduledObserver", "build_scheduled_observer", "interpolate", "speed_grid",
]

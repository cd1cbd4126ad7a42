"""Observer design (pole placement, observability, speed scheduling) and the observer bank."""
from observers.bank import SENSORS, ObserverBank
from observers.config import OBSERVER_BANKS, bank_from_config
from observers.design import (ObservabilityReport, check_observable, discrete_observer_gain, discretise,
                              observability_report, place_observer_gain)
from observers.grid import interpolate, speed_grid
from observers.model import vehicle_modes
from observers.poles import DEFAULT_POLES, check_poles
from observers.schedule import ScheduledObserver, build_scheduled_observer

__all__ = [
    "DEFAULT_POLES", "OBSERVER_BANKS", "SENSORS", "ObserverBank", "bank_from_config", "vehicle_modes",
    "ObservabilityReport", "check_observable", "check_poles", "discrete_observer_gain", "discretise",
    "observability_report", "place_observer_gain",
    "ScheduledObserver", "build_scheduled_observer", "interpolate", "speed_grid",
]

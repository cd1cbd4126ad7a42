"""Fixtures shared by the tests: the shipped vehicles (loaded once per session; VehicleParams is frozen)
and the repository's paths (also importable at collection time from ``tests.paths``)."""
import pytest

from tests.paths import ROOT, SCENARIOS


@pytest.fixture(scope="session")
def sedan():
    """The shipped sedan (``vehicle_models/vehicles/sedan.yaml``)."""
    from vehicle_models.params import load_vehicle

    return load_vehicle("sedan")


@pytest.fixture(scope="session")
def suv():
    """The shipped SUV."""
    from vehicle_models.params import load_vehicle

    return load_vehicle("suv")


@pytest.fixture(scope="session")
def root():
    """The repository root (a Path)."""
    return ROOT


@pytest.fixture(scope="session")
def scenarios():
    """The shipped scenarios' folder (a Path)."""
    return SCENARIOS

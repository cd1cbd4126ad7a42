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


@pytest.fixture(scope="session", autouse=True)
def _design_cache(tmp_path_factory):
    """Designed observer banks (``observers.cache``) are cached in this session's own folder, not the user's."""
    import os

    old = os.environ.get("DIAGBENCH_CACHE")
    os.environ["DIAGBENCH_CACHE"] = str(tmp_path_factory.mktemp("diagbench-cache"))
    yield
    if old is None:
        os.environ.pop("DIAGBENCH_CACHE", None)
    else:
        os.environ["DIAGBENCH_CACHE"] = old

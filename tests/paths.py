"""The repository's paths, for the tests (``from tests.paths import ROOT``); shared fixtures are in conftest.py."""
from pathlib import Path

#: the repository root
ROOT = Path(__file__).resolve().parents[1]
#: the shipped scenarios and studies
SCENARIOS = ROOT / "fault_scenarios"
#: the shipped examples (track log, mappings, scripts)
EXAMPLES = ROOT / "examples"
#: the tests' own data files
DATA = ROOT / "tests" / "data"
#: the read-only shared folder beside the repository (real logs)
SHARED = ROOT.parent / "shared"

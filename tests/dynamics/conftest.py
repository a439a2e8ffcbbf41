import sys
from pathlib import Path

import pytest

from cosim.dynamics import VehicleParams

# the scalar reference model lives next to the tests
sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture
def params() -> VehicleParams:
    return VehicleParams()

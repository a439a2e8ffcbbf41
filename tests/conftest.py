from pathlib import Path

import pytest

from cosim.scenario import NETS_DIR


@pytest.fixture
def ring_net() -> Path:
    return NETS_DIR / "ring_2km" / "ring_2km.net.xml"

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture
def ring_net() -> Path:
    return REPO / "sumo_nets" / "ring_2km" / "ring_2km.net.xml"

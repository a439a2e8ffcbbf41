import pytest


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "gui: integration test that runs sumo-gui (TraCI) under Xvfb")

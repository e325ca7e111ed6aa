"""The ``ardupilot`` marker: flights against the real ArduCopter SITL in ../shared/peers."""

import pytest


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers",
        "ardupilot: flights against the real ArduCopter SITL in ../shared/peers/ardupilot-sitl "
        "(skipped when absent)",
    )

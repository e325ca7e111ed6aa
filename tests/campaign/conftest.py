"""Fixtures of the campaign tests."""

from __future__ import annotations

import pytest

from tests.campaign.helpers import SMALL_SPEC


@pytest.fixture
def small_spec_text() -> str:
    """The TOML text of the small campaign."""
    return SMALL_SPEC

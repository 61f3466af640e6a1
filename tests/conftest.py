"""Shared fixtures of the edmsim test suite (helpers live in ``_support.py``)."""

from __future__ import annotations

import pytest
from hypothesis import settings

from edmsim import SystemParams, lee2016

# numba-compiled scalars are fast: many examples, no per-example deadline (the first call
# may compile), and no example database written into the working tree
settings.register_profile("edmsim", max_examples=200, deadline=None, database=None)
settings.load_profile("edmsim")


@pytest.fixture(scope="session")
def preset() -> SystemParams:
    """The lee2016 preset (frozen, so one instance serves every test)."""
    return lee2016()

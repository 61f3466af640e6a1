"""Shared fixtures of the edmsim test suite (helpers live in ``_support.py``)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from hypothesis import settings

from edmsim import SystemParams, lee2016
from edmsim.parameters.info import _WARNED

# numba-compiled scalars are fast: many examples, no per-example deadline (the first call
# may compile), and no example database written into the working tree
settings.register_profile("edmsim", max_examples=200, deadline=None, database=None)
settings.load_profile("edmsim")


@pytest.fixture(autouse=True)
def _fresh_plausibility_warnings() -> Iterator[None]:
    """Each field warns once per process: every test starts with no field warned yet, so
    what a test sees does not depend on the tests before it."""
    _WARNED.clear()
    yield
    _WARNED.clear()


@pytest.fixture(scope="session")
def preset() -> SystemParams:
    """The lee2016 preset (frozen, so one instance serves every test)."""
    return lee2016()

"""Fixtures of the validator tests: the seed gearbox tables."""

from __future__ import annotations

import pytest

from mrid.validation.simulate import seed_gearbox_table


@pytest.fixture(scope="session")
def table_text():
    """Seed Table 1, text-order reading (mrid.tables.seed_table, or the stand-in)."""
    return seed_gearbox_table("text-order")


@pytest.fixture(scope="session")
def table_swapped():
    """Seed Table 1, swapped reading."""
    return seed_gearbox_table("swapped")

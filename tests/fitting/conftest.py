import pytest
from synthetic_bouc_wen import seed_truth_dict


@pytest.fixture(scope="session")
def seed_truth():
    """Table 1 of the seed (text-order reading), as a device to recover."""
    return seed_truth_dict()

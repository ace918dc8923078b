import pytest


@pytest.fixture(scope="session")
def walker_b():
    from headstab_gym import Walker

    return Walker("B")

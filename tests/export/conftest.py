"""Fixtures of the export tests."""

import pytest

from nnbc.scenario.spec import default


@pytest.fixture(scope="module")
def scn():
    return default()

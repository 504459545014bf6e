import numpy as np
import pytest

from nnbc.controllers import design_lead
from nnbc.plant import paper_model


@pytest.fixture(scope="session")
def model():
    return paper_model()


@pytest.fixture(scope="session")
def lead(model):
    return design_lead(model, 5.0, 60.0)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)

import numpy as np
import pytest

from nnbc.model.lead import design_lead
from nnbc.model.plant import paper_model


@pytest.fixture(scope="session")
def model():
    return paper_model()


@pytest.fixture(scope="session")
def lead(model):
    return design_lead(model, 5.0, 60.0)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)

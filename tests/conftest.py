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


@pytest.fixture(scope="module")
def scn():
    """The paper scenario (a test module may define its own)."""
    from nnbc.scenario.spec import default

    return default()


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


#: A scenario that runs in a fraction of a second (one 0.05 s step): the CLI's file
#: handling, not its numbers, is what tests using it look at.
TINY_SCENARIO = """name = "tiny"
[simulation]
seeds = 1
[conditions.nominal]
offset = 0.0
[experiments.s]
kind = "step"
duration = 0.05
[compensators.constant-bias]
"""


@pytest.fixture
def tiny_scenario(tmp_path):
    """``tiny.toml`` in ``tmp_path`` (:data:`TINY_SCENARIO`; ``extra`` compensators can be
    appended by the test)."""
    p = tmp_path / "tiny.toml"
    p.write_text(TINY_SCENARIO)
    return p

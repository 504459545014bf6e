"""Run inputs (nnbc.sim.inputs): checked once with the key named, and the streamed
source hands out the same chunks as the whole arrays."""

import numpy as np
import pytest

from nnbc.errors import InputError
from nnbc.model import plant as P
from nnbc.sim.inputs import ArrayInputs, StreamedInputs, check_settings


@pytest.fixture(scope="module")
def model():
    return P.paper_model()


def test_streamed_chunks_equal_the_whole_arrays(model):
    n = 1000
    t = np.arange(n) * model.ts
    ref = np.sin(7 * t)
    a0, b0 = model.edges
    shift = 0.01 * t

    def edges_fn(k0, k1):
        return a0 + shift[k0:k1], b0 + shift[k0:k1]

    whole = ArrayInputs(model, ref, edges=(a0 + shift, b0 + shift))
    streamed = StreamedInputs(model, n, ref_fn=lambda tt: np.sin(7 * tt), edges_fn=edges_fn)
    streamed.start(1)
    for k0, k1 in ((0, 1), (1, 400), (400, 1000)):
        for got, want in zip(streamed.chunk(k0, k1), whole.chunk(k0, k1), strict=True):
            if want is None:
                assert got is None
            else:
                np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("kw,key", [
    ({"edges": (0.8, 0.7)}, "edges"),
    ({"edges": (np.zeros(3), 1.0)}, "plant.a"),
    ({"extra_noise": np.zeros(4)}, "sensor.spike"),
])
def test_bad_arrays_name_their_key(model, kw, key):
    with pytest.raises(InputError) as e:
        ArrayInputs(model, np.zeros(100), **kw)
    assert e.value.key == key


def test_bad_reference_and_settings(model):
    with pytest.raises(InputError, match="two samples"):
        ArrayInputs(model, np.zeros(1))
    ref = np.zeros(10)
    ref[3] = np.inf
    with pytest.raises(InputError, match="t = 0.0003"):
        ArrayInputs(model, ref)
    with pytest.raises(InputError, match="finite"):
        StreamedInputs(model, 10, ref_fn=lambda t: np.full(len(t), np.nan)).chunk(0, 10)
    for kw, key in (({"decim": 0}, "simulation.decimate"), ({"decim": 3, "chunk": 10},
                    "simulation.chunk"), ({"noise_std": -1.0}, "plant.noise_std"),
                    ({"quant": np.nan}, "sensor.quantization")):
        with pytest.raises(InputError) as e:
            check_settings(**kw)
        assert e.value.key == key

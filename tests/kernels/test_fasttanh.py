"""nnbc.fasttanh against the C library's tanh, and the NN step's range-reduced path
against its general path."""

import math

import numpy as np
import pytest
from numba import njit

from nnbc.compensators.base import Context
from nnbc.compensators.nn import NNPaper, NNTracking
from nnbc.kernels.fasttanh import SMALL, tanh
from nnbc.kernels.fasttanh import tanh_small as _tanh_small
from nnbc.kernels.nn import NP, nn_step
from nnbc.kernels.records import nn_settings


@njit(cache=False, error_model="numpy")
def tanh_array(x, out):
    """``out[i] = tanh(x[i])``: the kernel's tanh over an array."""
    for i in range(x.shape[0]):
        out[i] = tanh(x[i])
    return out


def ulps(a, b):
    """Distance in units in the last place (same-sign finite doubles)."""
    ia = a.view(np.int64).astype(object)
    ib = b.view(np.int64).astype(object)
    return np.array([abs(x - y) for x, y in zip(ia, ib, strict=True)])


def test_accuracy_against_libm():
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.uniform(-1, 1, 100_000), rng.uniform(-25, 25, 100_000),
                        rng.standard_normal(50_000) * 1e-6, [0.0, -0.0, 0.625, -0.625,
                                                             22.0, -22.0, 700.0, -1e300]])
    got = tanh_array(x, np.empty_like(x))
    ref = np.array([math.tanh(v) for v in x])
    same_sign = np.sign(got) == np.sign(ref)
    assert same_sign.all()
    assert ulps(np.abs(got), np.abs(ref)).max() <= 3
    assert np.signbit(got[np.flatnonzero(x == 0)]).tolist() == [False, True]
    assert np.isnan(tanh_array(np.array([np.nan]), np.empty(1))[0])


def test_small_branch_is_the_same_bits():
    x = np.random.default_rng(1).uniform(-SMALL, SMALL, 200_000)
    x = x[np.abs(x) < SMALL]
    general = tanh_array(x, np.empty_like(x))
    small = np.array([_tanh_small.py_func(v) for v in x[:20_000]])
    np.testing.assert_array_equal(small, general[:20_000])


@pytest.mark.parametrize("cls", [NNPaper, NNTracking])
def test_nn_step_small_path_equals_general_path(model, lead, cls):
    """With the paper's weight ranges the pre-activations stay below 0.4, so the step
    takes the range-reduced layers; forcing the general fast tanh gives the same bits."""
    ctx = Context(model, lead, model.ts)
    p, s = cls().pack(ctx, np.random.default_rng(4))
    assert p[NP.small] == 1.0
    p_gen = p.copy()
    p_gen[NP.small] = 0.0
    s_gen = s.copy()
    d1, d2 = np.zeros(2), np.zeros(2)
    rng = np.random.default_rng(5)
    for _ in range(3000):
        r, e = rng.standard_normal() * 0.5, rng.standard_normal() * 0.01
        u1, f1 = nn_step(nn_settings(p), p, s, r, e, d1)
        u2, f2 = nn_step(nn_settings(p_gen), p_gen, s_gen, r, e, d2)
        assert u1 == u2 and f1 == f2
    np.testing.assert_array_equal(s, s_gen)


def test_wide_ranges_take_the_general_path(model, lead):
    p, _ = NNPaper(v_range=1.0, v0_range=1.0).pack(Context(model, lead, model.ts),
                                                 np.random.default_rng(0))
    assert p[NP.small] == 0.0

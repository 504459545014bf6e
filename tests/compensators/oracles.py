"""Independent numpy evaluations of the compensators' laws (test oracles)."""

import numpy as np

from nnbc.compensators.nn import NNPaper
from nnbc.kernels.codes import Law


def forward_numpy(comp: NNPaper, wts: dict, r: float, e_prev_dedt: float, wnn_prev: float,
                  rmax_prev: float, bias: float):
    """Independent numpy forward pass of one sample given de/dt (for tests):
    returns ``(w_NN, u, tau_hat, sigma, sigma_i, E, x_n)``."""
    x1 = r + wnn_prev if comp.self_ref else r
    w = np.array([x1 / (abs(x1) + comp.eps_w), e_prev_dedt / (abs(e_prev_dedt) + comp.eps_de)])
    sig_i = np.tanh(wts["Vi"].T @ w + wts["v0i"])
    wnn = float(wts["Wi"] @ sig_i)
    u = r + bias + wnn
    x = r + wnn if comp.nn1_input == "deviation" else u
    xn = x / (max(rmax_prev, abs(x)) + comp.eps1)
    sig = np.tanh(wts["V"] * xn + wts["v0"])
    nn1 = float(wts["W"] @ sig)
    tau_hat = nn1 if comp.law == Law.PAPER else x - nn1
    return wnn, u, tau_hat, sig, sig_i, r - tau_hat, xn

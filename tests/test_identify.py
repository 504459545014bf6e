"""Hammerstein-Wiener identification (src/nnbc/identify.py)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from nnbc.identify import core as ident
from nnbc.model.plant import load_model, paper_model, simulate_open_loop

REPO = Path(__file__).resolve().parents[1]
SJOBERG = REPO.parent / "shared" / "data" / "hydraulic_actuator_sjoberg1995.mat"
N = 100_000  # 10 s at Ts = 1e-4: half estimation, half validation


@pytest.fixture(scope="module")
def truth():
    return paper_model()


@pytest.fixture(scope="module")
def loop_data(truth):
    ref = ident.random_pulse_train(N, truth.ts, seed=1)
    u, y, _ = ident.closed_loop_data(truth, ref)
    return ref, u, y


@pytest.fixture(scope="module")
def fit_clean(truth, loop_data):
    _, u, y = loop_data
    return ident.identify(u, y, truth.ts, orders=(2, 3, 3), input_nl="deadzone",
                          output_nl="poly2", split=0.5, n_starts=3, integrator=True)


def _edge_errors(model, truth):
    width = truth.edges[1] - truth.edges[0]
    return [abs(m - t) / width for m, t in zip(model.edges, truth.edges, strict=True)]


# ------------------------------------------------------------------ fit measure
def test_fit_percent_matches_independent_formula():
    rng = np.random.default_rng(3)
    y = rng.standard_normal(500).cumsum()
    yhat = y + 0.3 * rng.standard_normal(500)
    num = np.sqrt(sum((a - b) ** 2 for a, b in zip(y, yhat, strict=True)))
    mean = sum(y) / len(y)
    den = np.sqrt(sum((a - mean) ** 2 for a in y))
    assert ident.fit_percent(y, yhat) == pytest.approx(100 * (1 - num / den), rel=1e-12)
    assert ident.fit_percent(y, y) == 100.0
    assert ident.fit_percent(y, np.full_like(y, y.mean())) == pytest.approx(0.0, abs=1e-12)
    assert ident.rms(y - yhat) == pytest.approx(np.sqrt(np.mean((y - yhat) ** 2)))


def test_vectorised_simulation_matches_plant_kernel(truth):
    """The fit's numpy/lfilter simulation equals plant.simulate_open_loop."""
    rng = np.random.default_rng(0)
    u = 0.7 + 0.3 * np.sin(np.arange(3000) * 2e-3) + 0.05 * rng.standard_normal(3000)
    for model in (truth, truth.__class__(input_nl="pwl", input_params=(0, 0.5, 1, 0, 0.2, 1.3),
                                         output_nl="pwl",
                                         output_params=(-100, 0, 100, -1, 0.1, 0.5))):
        y_ref = simulate_open_loop(model, u)[0]
        pk = model.pack()
        w = ident._f_in(model.input_nl, np.asarray(model.input_params), u)
        from scipy.signal import lfilter

        y = ident._f_out(model.output_nl, np.asarray(model.output_params),
                         lfilter(pk.num, pk.den, w))
        np.testing.assert_allclose(y, y_ref, rtol=1e-9, atol=1e-12)


# -------------------------------------------------------------------- recovery
def test_recovery_noise_free(truth, fit_clean):
    r = fit_clean
    assert r.converged
    assert max(_edge_errors(r.model, truth)) < 0.02
    assert r.fit_val >= 99.5
    # the linear block x output map is only defined up to the x scale: compare the
    # overall product through its response, not individual coefficients
    u = 0.6946 + 0.3 * np.sin(np.arange(20000) * 1e-3)
    y_true = simulate_open_loop(truth, u)[0]
    y_id = simulate_open_loop(r.model, u)[0]
    assert ident.fit_percent(y_true, y_id) > 99.5


def test_recovery_with_measurement_noise(truth, loop_data):
    ref, _, y0 = loop_data
    u, y, y_true = ident.closed_loop_data(truth, ref, noise_std=0.01 * np.std(y0), seed=0)
    r = ident.identify(u, y, truth.ts, orders=(2, 3, 3), n_starts=3, integrator=True)
    assert r.converged
    assert max(_edge_errors(r.model, truth)) < 0.02
    assert r.fit_val >= 95.0


def test_identified_model_reproduces_closed_loop_metrics(tmp_path, fit_clean):
    """The identified model, written as a model file and loaded back as the plant of a
    scenario (lead designed on it, constant bias at its identified zone centre, as
    ``nnbc run`` does), gives the pulse metrics of the true model within 5 %."""
    from nnbc.model.plant import save_model
    from nnbc.studies import scenario
    from nnbc.studies.experiments import run_case

    save_model(fit_clean.model, tmp_path / "identified.toml")
    tables = {"conditions": {"nominal": {}}, "experiments": {"pulse": {"kind": "pulse"}},
              "compensators": {"constant-bias": {}}}
    true_scn = scenario.build(tables)
    (tmp_path / "s.toml").write_text(
        '[plant]\nmodel = "identified.toml"\n[conditions.nominal]\n'
        '[experiments.pulse]\nkind = "pulse"\n[compensators.constant-bias]\n')
    id_scn = scenario.load(tmp_path / "s.toml")
    m_true = run_case(true_scn, "nominal", "pulse", "constant-bias", 0).metrics
    m_id = run_case(id_scn, "nominal", "pulse", "constant-bias", 0).metrics
    for key in ("iae", "rms_error", "sse_pos", "sse_neg", "sse_zero", "max_abs_error"):
        assert m_id[key] == pytest.approx(m_true[key], rel=0.05), key


def test_model_file_round_trip(tmp_path, fit_clean):
    from nnbc.model.plant import save_model

    p = tmp_path / "m.toml"
    save_model(fit_clean.model, p, extra={"fit": {"fit_val_percent": fit_clean.fit_val}})
    m = load_model(p)
    assert m == fit_clean.model
    u = np.linspace(0.5, 0.9, 500)
    np.testing.assert_array_equal(simulate_open_loop(m, u)[0],
                                  simulate_open_loop(fit_clean.model, u)[0])


# ------------------------------------------------------------------ data / errors
def _write_csv(path, cols: dict):
    names = list(cols)
    n = max(len(v) for v in cols.values())
    lines = [",".join(names)]
    for i in range(n):
        lines.append(",".join(str(cols[c][i]) if i < len(cols[c]) else "" for c in names))
    path.write_text("\n".join(lines) + "\n")


def test_load_data_formats(tmp_path):
    u = np.linspace(0, 1, 50)
    y = u ** 2
    _write_csv(tmp_path / "d.csv", {"u": u, "y": y})
    np.savez(tmp_path / "d.npz", u=u, y=y)
    import scipy.io

    scipy.io.savemat(tmp_path / "d.mat", {"u": u[:, None], "y": y[:, None]})
    for ext in ("csv", "npz", "mat"):
        uu, yy = ident.load_data(tmp_path / f"d.{ext}", "u", "y")
        np.testing.assert_allclose(uu, u)
        np.testing.assert_allclose(yy, y)


@pytest.mark.parametrize("case, pattern", [
    ("missing", "no (column|array|variable) 'y'"),
    ("length", "has 60 samples but output"),
    ("nan", "non-finite value .* at sample 7"),
    ("constant", "is constant"),
])
def test_load_data_errors(tmp_path, case, pattern):
    u = np.linspace(0, 1, 60)
    y = np.sin(u)
    if case == "missing":
        np.savez(tmp_path / "d.npz", u=u, z=y)
    elif case == "length":
        np.savez(tmp_path / "d.npz", u=u, y=y[:-5])
    elif case == "nan":
        y = y.copy()
        y[7] = np.nan
        np.savez(tmp_path / "d.npz", u=u, y=y)
    else:
        np.savez(tmp_path / "d.npz", u=u, y=np.ones(60))
    with pytest.raises(ValueError, match=pattern) as ei:
        ident.load_data(tmp_path / "d.npz", "u", "y")
    assert "\n" not in str(ei.value)


def _cli(argv):
    parser = argparse.ArgumentParser(prog="nnbc")
    sub = parser.add_subparsers(dest="cmd")
    ident.add_parser(sub)
    args = parser.parse_args(["identify", *argv])
    return args.func(args)


@pytest.mark.parametrize("case", ["missing", "length", "nan", "constant", "few"])
def test_cli_errors_exit_2_and_write_nothing(tmp_path, capsys, case):
    rng = np.random.default_rng(0)
    n = 40 if case == "few" else 300
    u = rng.standard_normal(n)
    y = np.convolve(u, [0, 0.5, 0.3])[:n]
    cols = {"u": list(u), "y": list(y)}
    if case == "missing":
        cols = {"u": list(u), "p": list(y)}
    elif case == "length":
        cols["y"] = cols["y"][:-3]
    elif case == "nan":
        cols["y"][11] = "nan"
    elif case == "constant":
        cols["u"] = [1.5] * n
    _write_csv(tmp_path / "d.csv", cols)
    out = tmp_path / "out"
    rc = _cli([str(tmp_path / "d.csv"), "--input", "u", "--output", "y", "--ts", "0.01",
               "--input-nl", "none", "--orders", "2", "2", "1", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("nnbc identify: ") and err.count("\n") == 1
    assert not out.exists()


def test_too_few_samples_for_orders():
    u = np.random.default_rng(1).standard_normal(30)
    with pytest.raises(ValueError, match="too few samples"):
        ident.identify(u, np.cumsum(u), 1.0, orders=(3, 4, 1), input_nl="none",
                       output_nl="poly3")


def test_unstable_model_never_returned_as_converged():
    """Data from an exponentially growing system: either the fit is refused with a
    message naming the instability, or the returned model is stable."""
    rng = np.random.default_rng(2)
    u = rng.standard_normal(400)
    from scipy.signal import lfilter

    y = lfilter([0, 1.0], [1, -1.02], u)
    try:
        r = ident.identify(u, y, 1.0, orders=(1, 1, 1), input_nl="none", output_nl="none",
                           pole_tol=1e-3)
    except ident.IdentificationError as exc:
        assert "unstable" in str(exc) or "diverges" in str(exc) or "converged" in str(exc)
    else:
        assert r.converged and r.max_pole <= 1 + 1e-3
    r = ident.identify(u, y, 1.0, orders=(1, 1, 1), input_nl="none", output_nl="none",
                       strict=False)
    assert r.converged == (r.max_pole <= 1 + 1e-3 and np.all(np.isfinite(r.yhat)))


def test_cli_end_to_end(tmp_path, truth, capsys):
    ref = ident.random_pulse_train(30_000, truth.ts, seed=4)
    u, y, _ = ident.closed_loop_data(truth, ref)
    np.savez(tmp_path / "bench.npz", cmd=u, pos=y)
    out = tmp_path / "out"
    rc = _cli([str(tmp_path / "bench.npz"), "--input", "cmd", "--output", "pos", "--ts", "1e-4",
               "--input-nl", "deadzone", "--orders", "2", "3", "3", "--output-nl", "poly2",
               "--integrator", "--starts", "2", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["fit.png", "model.toml", "summary.json",
                                                      "summary.md"]
    m = load_model(out / "model.toml")
    assert m.input_nl == "deadzone" and m.ts == 1e-4
    s = json.loads((out / "summary.json").read_text())
    assert s["fit_val_percent"] > 99
    assert (out / "fit.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# ------------------------------------------------------------------ real data
@pytest.mark.skipif(not SJOBERG.is_file(), reason=f"shared data absent: {SJOBERG}")
def test_sjoberg_hydraulic_actuator():
    u, y = ident.load_data(SJOBERG, "u", "p")
    assert u.size == 1024
    lin = ident.identify(u, y, 1.0, orders=(1, 4, 0), input_nl="none", output_nl="poly1",
                         split=0.5, n_starts=3)
    hw = ident.identify(u, y, 1.0, orders=(2, 3, 1), input_nl="poly5", output_nl="poly3",
                        split=0.5, n_starts=6, probe_nfev=60, n_refine=3)
    assert hw.n_est == 512
    assert 30 <= lin.fit_val <= 55
    assert hw.fit_val >= 65.0
    assert hw.fit_val > lin.fit_val + 15

# %% [markdown]
# # A tour of nnbc from Python (scripts and notebooks)
#
# Run as a script (`python examples/tour.py`, about 20 s the first time, while numba
# compiles) or open it in Jupyter/VS Code: the `# %%` markers are cells (jupytext's
# "percent" format). Everything here is `nnbc`'s public API (`nnbc.__all__`) plus the
# figure helpers of `nnbc.report.plots`; figures go to `tour-output/`.
#
# 1. the identified actuator model and the lead design (paper eqs. 1-3, Section III.A);
# 2. the pulse experiment with the true zone shifted: constant bias, the best classical
#    fix, and `nn-zone`, which learns the null bias and both edges;
# 3. identification of a Hammerstein-Wiener model from (here: simulated) rig data;
# 4. the controller as C, checked in software-in-the-loop against the Python kernel.

# %%
import shutil
from pathlib import Path

import nnbc
from nnbc.report.plots import experiment_figure

OUT = Path("tour-output")
OUT.mkdir(exist_ok=True)

model = nnbc.paper_model()                       # eqs. (1)-(3), continuous dead zone
lead = nnbc.design_lead(model, fc=5.0, pm=60.0)  # crossover 5 Hz, phase margin 60 deg
m = nnbc.margins(model, lead)
print(f"dead zone [{model.edges[0]:.4f}, {model.edges[1]:.4f}] command units, Ts = {model.ts:g} s; "
      f"lead K = {lead.K:.3f}: phase margin {m['phase_margin_deg']:.1f} deg, "
      f"gain margin {m['gain_margin']:.2f}")

# %% [markdown]
# ## 2. The pulse experiment with the zone 0.05 below the identified one
# The compensators are built from the identified model; the true plant's zone moved
# (temperature, wear). `edges` sets the true zone of every sample.

# %%
t = nnbc.time_grid(8.0, model.ts)
ref = nnbc.make_reference(t, "pulse")            # +1 on [1, 3) s, -1 on [5, 7) s
edges = (model.edges[0] - 0.05, model.edges[1] - 0.05)
results = {}
for name in ("constant-bias", "lead-integral", "nn-zone"):
    res = nnbc.simulate(model, lead, nnbc.make_compensator(name), ref, seed=0, edges=edges)
    results[name] = res
    print(f"{name:14s} steady-state error {res.metrics['sse_mean']:.2e} LVDT units, "
          f"IAE {res.metrics['iae']:.3f} LVDT units * s")
z = results["nn-zone"].metrics
# (one 8 s pulse shows the lower edge well; an edge estimated too wide shows only in an
# overshoot, so the upper one converges more slowly: docs/zone.md, docs/heldout.md)
print(f"nn-zone learned the zone [{z['edge_lower_estimate']:.4f}, "
      f"{z['edge_upper_estimate']:.4f}] (true [{edges[0]:.4f}, {edges[1]:.4f}]), "
      f"null bias {z['null_bias_estimate']:.4f}")
fig = experiment_figure(list(results.values()), OUT / "pulse.png",
                        title="pulse, true zone 0.05 below the identified one")

# %%
try:                                             # the logs as a table (needs pandas)
    print(results["nn-zone"].to_pandas().describe().loc[["mean", "max"]])
except ImportError:
    print("pip install pandas for SimResult.to_pandas()")

# %% [markdown]
# ## 3. Identification from rig data
# Here the "rig" is nnbc's own closed loop with measurement noise; with your data, read
# the columns from your file (`nnbc identify` reads CSV, MAT and NPZ, docs/identification.md).

# %%
from nnbc.identify.synthetic import closed_loop_data, random_pulse_train  # noqa: E402

ref_id = random_pulse_train(100_000, model.ts, seed=1)  # 10 s of random levels
u, y_meas, _ = closed_loop_data(model, ref_id, noise_std=1e-3)
# the paper's structure: dead zone, OE(2,3,3) with an integrator, quadratic output;
# the first half estimates, the second half validates (simulation, not prediction)
fit = nnbc.identify(u, y_meas, model.ts, orders=(2, 3, 3), input_nl="deadzone",
                    output_nl="poly2", integrator=True, split=0.5, n_starts=3)
a_id, b_id = fit.model.edges
print(f"identified dead zone [{a_id:.4f}, {b_id:.4f}] (true [{model.edges[0]:.4f}, "
      f"{model.edges[1]:.4f}]), validation fit {fit.fit_val:.1f} %")
nnbc.save_model(fit.model, OUT / "identified.toml")  # usable by nnbc run / export-fmu

# %% [markdown]
# ## 4. The controller as C, verified in software-in-the-loop
# Needs a C compiler (`apt-get install gcc`); docs/embedded.md has the Cortex-M part.

# %%
if shutil.which("cc") or shutil.which("gcc"):
    from nnbc.export.c import write_export
    from nnbc.export.sil import verify

    scn = nnbc.paper_scenario()
    write_export(nnbc.generate_c(scn, "nn-zone", real="double"), OUT / "nn-zone-c")
    rep = verify(OUT / "nn-zone-c", scn, long_seconds=0.0,
                 conditions=["bias-offset-minus"])
    for e in rep["experiments"]:
        print(f"C vs Python kernel, {e['experiment']}: bit-identical u "
              f"{e['bit_identical_u']}, max |u_C - u_py| = {e['max_abs_du']:g}")
else:
    print("no C compiler: skipping the C export (apt-get install gcc)")

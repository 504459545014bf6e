"""The ``nnbc explore`` page: a Bokeh server application on 127.0.0.1.

Every control change asks for a new computation (:func:`nnbc.explore.session.compute`);
the computation runs on a worker thread, never on the server's event loop, and changes that
arrive while one runs are folded into a single next run (the page shows the latest
settings, and never queues a backlog while a slider moves).  A bad value shows a message in
the page (the plots keep the last good run); nothing reaches the server log as a traceback.

BokehJS is served by the Bokeh server itself from the installed package
(``BOKEH_RESOURCES=server``): the page loads nothing from the internet.
"""

from __future__ import annotations

import dataclasses
import html
import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from functools import partial
from pathlib import Path

import numpy as np
from bokeh.layouts import column, row
from bokeh.models import (
    BoxAnnotation,
    Button,
    ColumnDataSource,
    Div,
    Legend,
    LegendItem,
    MultiChoice,
    PreText,
    Range1d,
    Select,
    Slider,
    Spinner,
    TextInput,
)
from bokeh.plotting import figure

from nnbc.explore import session as _s

#: Line colours, in the order the compensators are chosen (Category10, red second).
PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2",
           "#7f7f7f", "#bcbd22", "#17becf")
#: Width of the control column and of each plot [px].
CONTROL_WIDTH = 330
PLOT_W, PLOT_H = 560, 250


def _field_default(f) -> str:
    if f.default is not dataclasses.MISSING:
        return "default" if f.default is None else repr(f.default).strip("'")
    return ""


class Page:
    """One browser session's page.

    Parameters
    ----------
    doc : bokeh.document.Document
    settings : Settings
        The initial control values.
    out_dir : path
        Where "export" writes ``scenario.toml`` and the PNG figures.
    threaded : bool
        Run computations on a worker thread (the server); ``False`` runs them at once in
        the callback (tests, the benchmark).
    """

    def __init__(self, doc, settings: _s.Settings | None = None, out_dir="nnbc-explore",
                 threaded: bool = True):
        from nnbc.compensators import COMPENSATORS
        from nnbc.scenario.references import REFERENCES

        self.doc = doc
        self.out_dir = Path(out_dir)
        self.settings = (settings or _s.Settings()).copy()
        self.executor = ThreadPoolExecutor(max_workers=1) if threaded else None
        self.busy = False
        self.dirty = False
        self.cache: dict = {}
        self.outcome = None
        self.runs_done = 0
        self.t_request = 0.0
        self.last_redraw = None  # seconds from the control change to the data sent
        self.comp_text = {name: {k: str(v) for k, v in opts.items()}
                          for name, opts in self.settings.compensators.items()}
        s = self.settings
        w = self.w = {}
        # ---------------------------------------------------------------- controls
        w["kind"] = Select(title="reference", value=s.kind, options=list(REFERENCES),
                           name="kind")
        w["duration"] = TextInput(title="duration [s]", value=str(s.duration),
                                  name="duration")
        self.ref_box = column(width=CONTROL_WIDTH)
        # slider ranges cover a start value taken from a scenario file
        w["offset"] = Slider(title="true-zone shift, offset [cmd units]",
                             start=min(-0.2, s.offset), end=max(0.2, s.offset), step=0.001,
                             value=s.offset, format="0.000", name="offset")
        from nnbc.model import plant as _plant

        w0 = _plant.DZ_B - _plant.DZ_A
        w["width"] = Slider(title="zone width b - a of plant and model (identified)",
                            start=0.0, end=max(0.4, s.width or 0.0), step=0.001,
                            value=w0 if s.width is None else s.width, format="0.000",
                            name="width")
        self.width0 = w0
        w["width_scale"] = Slider(title="true-zone width / identified width",
                                  start=min(0.2, s.width_scale), end=max(3.0, s.width_scale),
                                  step=0.01, value=s.width_scale, format="0.00",
                                  name="width_scale")
        w["noise_std"] = Slider(title="sensor noise std [LVDT units]", start=0.0,
                                end=max(0.01, s.noise_std), step=0.0001, value=s.noise_std,
                                format="0.0000", name="noise_std")
        w["drift"] = Select(title="drift profile", value=s.drift, options=list(_s.DRIFTS),
                            name="drift")
        w["shifts"] = TextInput(
            title=f"compare: also at true-zone shifts (comma list, up to {_s.MAX_SHIFTS}; "
                  "dashed in the error plot)", value=", ".join(f"{v:g}" for v in s.shifts),
            placeholder="e.g. -0.05, 0.05", name="shifts", width=CONTROL_WIDTH)
        self.drift_box = column(width=CONTROL_WIDTH)
        w["fc"] = Slider(title="lead crossover fc [Hz]", start=min(1.0, s.fc),
                         end=max(20.0, s.fc), step=0.1, value=s.fc, name="fc")
        w["pm"] = Slider(title="lead phase margin PM [deg]", start=min(20.0, s.pm),
                         end=max(85.0, s.pm), step=1.0, value=s.pm, name="pm")
        self.margins_div = Div(text="", width=CONTROL_WIDTH, height=60, name="margins")
        w["compensators"] = MultiChoice(title="compensators", value=list(s.compensators),
                                        options=list(COMPENSATORS), name="compensators",
                                        width=CONTROL_WIDTH)
        w["edit"] = Select(title="options of", value=next(iter(s.compensators), ""),
                           options=list(s.compensators), name="edit")
        self.comp_box = column(width=CONTROL_WIDTH)
        w["seed"] = Spinner(title="seed (stochastic compensators)", low=0, high=10_000, step=1,
                            value=s.seed, name="seed", mode="int")
        w["zoom"] = TextInput(title="error plot: half height [LVDT units], 'auto'",
                              value="auto", name="zoom")
        self.export_button = Button(label="export scenario TOML + PNG", button_type="primary",
                                    name="export")
        self.export_div = Div(text="", width=CONTROL_WIDTH, name="export_msg")
        self._rebuild_ref_options()
        self._rebuild_drift_options()
        self._rebuild_comp_options()
        for key in ("duration", "offset", "width", "width_scale", "noise_std", "fc", "pm",
                    "seed", "shifts"):
            w[key].on_change("value", self._changed)
        w["zoom"].on_change("value", lambda _a, _o, _n: self._apply_zoom())
        w["kind"].on_change("value", self._kind_changed)
        w["drift"].on_change("value", self._drift_changed)
        w["compensators"].on_change("value", self._comps_changed)
        w["edit"].on_change("value", lambda _a, _o, _n: self._rebuild_comp_options())
        self.export_button.on_click(self._export)

        # ------------------------------------------------------------------- plots
        self.status = Div(text="starting...", name="status", width=2 * PLOT_W - 120,
                          height=20)
        self.busy_div = Div(text="", name="busy", styles={"color": "#555"}, width=110,
                            height=20)
        self.message = Div(text="", name="message", width=2 * PLOT_W, height=40,
                           styles={"color": "#b00020", "font-weight": "bold"})
        tools = "pan,box_zoom,wheel_zoom,reset,save"
        f_y = figure(title="position y and reference", width=PLOT_W, height=PLOT_H,
                     tools=tools, x_axis_label="time [s]",
                     y_axis_label="position [LVDT units]", name="fig_position")
        f_e = figure(title="tracking error, zoomed (shaded: constant-bias steady-state band)",
                     width=PLOT_W, height=PLOT_H, tools=tools, x_range=f_y.x_range,
                     x_axis_label="time [s]", y_axis_label="error ref - y [LVDT units]",
                     y_range=Range1d(-0.05, 0.05), name="fig_error")
        f_u = figure(title="valve command u", width=PLOT_W, height=PLOT_H, tools=tools,
                     x_range=f_y.x_range, x_axis_label="time [s]",
                     y_axis_label="EHSV command u [command units]", name="fig_command")
        f_i = figure(title="compensation against command (second half) vs true zone inverse",
                     width=PLOT_W, height=PLOT_H, tools=tools,
                     x_axis_label="u - c0 [command units] (c0: identified centre)",
                     y_axis_label="u - r - c0 [command units]", name="fig_inverse",
                     x_range=Range1d(-0.3, 0.3))
        f_m = figure(title="Bode: lead design", width=PLOT_W, height=PLOT_H, tools=tools,
                     x_axis_type="log", x_axis_label="frequency [Hz]",
                     y_axis_label="magnitude [dB]", name="fig_bode_mag")
        f_p = figure(title="Bode: phase", width=PLOT_W, height=PLOT_H, tools=tools,
                     x_axis_type="log", x_range=f_m.x_range, x_axis_label="frequency [Hz]",
                     y_axis_label="phase [deg]", name="fig_bode_phase")
        self.figs = [f_y, f_e, f_u, f_i, f_m, f_p]
        self.band = BoxAnnotation(bottom=-0.0155, top=0.0155, fill_alpha=0.12,
                                  fill_color="gray")
        f_e.add_layout(self.band)
        self.src_ref = ColumnDataSource({"x": [], "y": []})
        r_ref = f_y.line("x", "y", source=self.src_ref, color="black", line_dash="dashed",
                         line_width=1.2)
        self.src = {}
        self.rend = {}
        items = [LegendItem(label="reference", renderers=[r_ref])]
        self.legend_items = {}
        for i, name in enumerate(COMPENSATORS):
            c = PALETTE[i % len(PALETTE)]
            srcs = {k: ColumnDataSource({"x": [], "y": []}) for k in ("y", "e", "u", "inv")}
            for j in range(_s.MAX_SHIFTS):
                srcs[f"e{j}"] = ColumnDataSource({"x": [], "y": []})
            rs = [f_y.line("x", "y", source=srcs["y"], color=c, line_width=1.3),
                  f_e.line("x", "y", source=srcs["e"], color=c, line_width=1.0),
                  f_u.line("x", "y", source=srcs["u"], color=c, line_width=0.8),
                  f_i.scatter("x", "y", source=srcs["inv"], color=c, size=2, alpha=0.4)]
            # the compared shifts: the same colour, dashed, in the error plot
            rs += [f_e.line("x", "y", source=srcs[f"e{j}"], color=c, line_width=0.9,
                            line_dash=("dashed", "dotted", "dashdot", "dotdash")[j],
                            alpha=0.8) for j in range(_s.MAX_SHIFTS)]
            for r in rs:
                r.visible = False
            self.src[name], self.rend[name] = srcs, rs
            item = LegendItem(label=name, renderers=[rs[0]], visible=False)
            self.legend_items[name] = item
            items.append(item)
        f_y.add_layout(Legend(items=items, location="top_right", label_text_font_size="8pt",
                              background_fill_alpha=0.6))
        self.src_true = ColumnDataSource({"x": [], "y": []})
        f_i.line("x", "y", source=self.src_true, color="black", line_width=1.6,
                 legend_label="exact inverse of the true zone")
        f_i.legend.location = "top_left"
        f_i.legend.label_text_font_size = "8pt"
        self.src_bode = ColumnDataSource({k: [] for k in ("f", "plant_db", "plant_deg",
                                                          "lead_db", "lead_deg", "loop_db",
                                                          "loop_deg")})
        for key, c, dash in (("plant", "#1f77b4", "solid"), ("lead", "green", "dashed"),
                             ("loop", "black", "solid")):
            f_m.line("f", key + "_db", source=self.src_bode, color=c, line_dash=dash,
                     legend_label=key)
            f_p.line("f", key + "_deg", source=self.src_bode, color=c, line_dash=dash,
                     legend_label=key)
        f_m.legend.label_text_font_size = f_p.legend.label_text_font_size = "8pt"
        f_p.legend.location = "bottom_left"
        # an HTML table: Bokeh's DataTable keeps showing old rows when only its data
        # changes (seen in Chromium with Bokeh 3.9), and a Div is cheaper to redraw
        self.table = Div(text="", width=2 * PLOT_W, height=300, name="metrics")
        self.toml = PreText(text="", width=2 * PLOT_W, height=420, name="toml")

        controls = column(
            Div(text="<b>nnbc explore</b>: reference", width=CONTROL_WIDTH),
            w["kind"], w["duration"], self.ref_box,
            Div(text="<b>conditions</b>", width=CONTROL_WIDTH),
            w["offset"], w["width_scale"], w["width"], w["noise_std"], w["drift"],
            self.drift_box, w["shifts"],
            Div(text="<b>lead design</b>", width=CONTROL_WIDTH),
            w["fc"], w["pm"], self.margins_div,
            Div(text="<b>compensators</b>", width=CONTROL_WIDTH),
            w["compensators"], w["seed"], w["edit"], self.comp_box,
            Div(text="<b>view and export</b>", width=CONTROL_WIDTH),
            w["zoom"], self.export_button, self.export_div, width=CONTROL_WIDTH)
        plots = column(row(self.status, self.busy_div), self.message, row(f_y, f_e),
                       row(f_u, f_i), row(f_m, f_p),
                       Div(text="<b>metrics</b> (seed shown; true values where known)"),
                       self.table, Div(text="<b>scenario</b> (what export writes)"),
                       self.toml)
        self.root = row(controls, plots)
        doc.add_root(self.root)
        doc.title = "nnbc explore"
        if self.executor is not None:
            doc.on_session_destroyed(lambda _ctx: self.executor.shutdown(wait=False))
        self.request()

    # ------------------------------------------------------------------ option boxes
    def _text_inputs(self, fields, store: dict, prefix: str, on_change):
        """TextInputs for ``fields`` (name -> default text), values from ``store`` (a
        note when there are none: Bokeh warns about an empty column)."""
        if not fields:
            return [Div(text="<i>no options</i>", width=CONTROL_WIDTH - 20)]
        out = []
        for key, default in fields.items():
            ti = TextInput(title=f"{key}", value=store.get(key, ""),
                           placeholder=default, name=f"{prefix}.{key}",
                           width=CONTROL_WIDTH - 20)
            ti.on_change("value", partial(on_change, key))
            out.append(ti)
        return out

    def _rebuild_ref_options(self):
        from nnbc.scenario.references import reference_options

        kind = self.w["kind"].value
        opts = reference_options(kind)
        store = {k: str(v) for k, v in self.settings.ref_options.items() if k in opts}
        self.settings.ref_options = dict(store)

        def changed(key, _attr, _old, new):
            self.settings.ref_options[key] = new
            self.request()

        self.ref_box.children = self._text_inputs(
            {k: str(v) for k, v in opts.items()}, store, "ref", changed)

    def _rebuild_drift_options(self):
        prof = _s.DRIFTS[self.w["drift"].value]
        store = {k: str(self.settings.drift_options.get(k, v)) for k, v in prof.items()}
        self.settings.drift_options = dict(store)

        def changed(key, _attr, _old, new):
            self.settings.drift_options[key] = new
            self.request()

        self.drift_box.children = self._text_inputs({k: str(v) for k, v in prof.items()},
                                                    store, "drift", changed)

    def _rebuild_comp_options(self):
        from nnbc.compensators import COMPENSATORS

        name = self.w["edit"].value
        if name not in COMPENSATORS:
            self.comp_box.children = self._text_inputs({}, {}, "", None)
            return
        fields = {f.name: _field_default(f) for f in dataclasses.fields(COMPENSATORS[name])}
        store = self.comp_text.setdefault(name, {})

        def changed(key, _attr, _old, new):
            self.comp_text[name][key] = new
            self.request()

        self.comp_box.children = self._text_inputs(fields, store, f"comp.{name}", changed)

    def _kind_changed(self, _attr, _old, _new):
        self.settings.ref_options = {}
        self._rebuild_ref_options()
        self.request()

    def _drift_changed(self, _attr, _old, _new):
        self.settings.drift_options = {}
        self._rebuild_drift_options()
        self.request()

    def _comps_changed(self, _attr, _old, new):
        self.w["edit"].options = list(new)
        if self.w["edit"].value not in new:
            self.w["edit"].value = new[0] if new else ""
        self.request()

    def _changed(self, _attr, _old, _new):
        self.request()

    # ------------------------------------------------------------------- computing
    def read_settings(self) -> _s.Settings:
        """The settings the controls show now (text parsed; no validation yet)."""
        w = self.w
        s = self.settings.copy()
        s.kind = w["kind"].value
        s.duration = _s.parse_value(w["duration"].value)
        # slider values to 9 decimals: 0.081, not 0.08100000000000002, in the scenario
        s.offset = round(float(w["offset"].value), 9)
        s.width_scale = round(float(w["width_scale"].value), 9)
        width = round(float(w["width"].value), 9)
        s.width = None if abs(width - self.width0) < 1e-12 else width
        s.noise_std = round(float(w["noise_std"].value), 9)
        s.drift = w["drift"].value
        s.fc = round(float(w["fc"].value), 9)
        s.pm = round(float(w["pm"].value), 9)
        seed = w["seed"].value
        s.seed = 0 if seed is None else int(seed) if float(seed).is_integer() else seed
        s.compensators = {name: dict(self.comp_text.get(name, {}))
                          for name in w["compensators"].value}
        s.shifts = tuple(x for x in (t.strip() for t in w["shifts"].value.split(",")) if x)
        return s

    def request(self):
        """A control changed: compute now, or after the computation under way."""
        self.t_request = time.perf_counter()
        if self.busy:
            self.dirty = True
            return
        self.busy = True
        self.dirty = False
        self.busy_div.text = "computing..."
        settings = self.read_settings()
        if self.executor is None:
            self._finish(*self._compute(settings))
        else:
            fut = self.executor.submit(self._compute, settings)
            fut.add_done_callback(self._done)

    def _done(self, fut):
        """Worker thread: hand the result to the event loop (thread-safe in Bokeh)."""
        try:
            self.doc.add_next_tick_callback(partial(self._finish, *fut.result()))
        except Exception:  # noqa: BLE001 - the session was closed meanwhile
            pass

    def _compute(self, settings):
        try:
            return _s.compute(settings, self.cache), None
        except ValueError as exc:  # ScenarioError and every input check
            return None, " ".join(str(exc).split())
        except Exception as exc:  # noqa: BLE001 - shown in the page, never a dead page
            print(f"nnbc explore: {type(exc).__name__}: {exc}", file=sys.stderr)
            return None, f"internal error: {type(exc).__name__}: {exc}"

    def _finish(self, outcome, error):
        # one document patch for the whole redraw (the browser renders once)
        self.doc.hold("combine")
        try:
            self.busy = False
            self.busy_div.text = ""
            if error is not None:
                self.message.text = html.escape(error)
            else:
                self.message.text = ""
                self._draw(outcome)
        finally:
            self.doc.unhold()
        if self.dirty:
            self.request()

    def _draw(self, out):
        self.outcome = out
        order = list(out.runs)
        for name, rs in self.rend.items():
            on = name in out.runs
            for r in rs:
                r.visible = on
                if on:  # colours by the order of choice: distinct for what is shown
                    c = PALETTE[order.index(name) % len(PALETTE)]
                    if r.glyph.line_color != c:
                        r.glyph.line_color = c
                        if hasattr(r.glyph, "fill_color"):
                            r.glyph.fill_color = c
            self.legend_items[name].visible = on
            if on:
                tr = out.runs[name].traces
                for key, src_key in (("y", "y"), ("e", "e"), ("u", "u"), ("inverse", "inv")):
                    x, y = tr[key]
                    self.src[name][src_key].data = {"x": np.asarray(x), "y": np.asarray(y)}
                shifted = list(out.runs[name].shifted.values())
                for j in range(_s.MAX_SHIFTS):
                    on_j = j < len(shifted)
                    rs[4 + j].visible = on_j
                    x, y = shifted[j][1] if on_j else ([], [])
                    if on_j or len(self.src[name][f"e{j}"].data["x"]):
                        self.src[name][f"e{j}"].data = {"x": np.asarray(x),
                                                        "y": np.asarray(y)}
            elif len(self.src[name]["y"].data["x"]):
                for src in self.src[name].values():
                    src.data = {"x": [], "y": []}
        first = next(iter(out.runs.values()))
        x, y = first.traces["ref"]
        self.src_ref.data = {"x": np.asarray(x), "y": np.asarray(y)}
        a, b = out.true_edges
        c0 = out.bias0
        # the neighbourhood of the zone: what sets the steady state
        a0, b0 = out.scenario.plant.edges  # identified zone
        lo, hi = min(a, a0) - c0 - 0.15, max(b, b0) - c0 + 0.15
        self.figs[3].x_range.start, self.figs[3].x_range.end = lo, hi
        self.src_true.data = {"x": [lo, a - c0, np.nan, b - c0, hi],
                              "y": [a - c0, a - c0, np.nan, b - c0, b - c0]}
        if self.src_bode.data.get("f") is not out.bode["f"]:
            self.src_bode.data = dict(out.bode)
        m = out.margins
        self.margins_div.text = (
            f"lead K = {out.scenario.lead.K:.4g}, fz = {out.scenario.lead.fz:.4g} Hz, "
            f"fp = {out.scenario.lead.fp:.4g} Hz<br>crossover {m['crossover_hz']:.3g} Hz, "
            f"phase margin {m['phase_margin_deg']:.3g} deg, gain margin "
            f"{m['gain_margin_db']:.3g} dB at {m['phase_crossover_hz']:.3g} Hz, closed loop "
            f"{'stable' if m['closed_loop_stable'] else 'UNSTABLE'}")
        self.band.bottom, self.band.top = -out.ss_band, out.ss_band
        self._apply_zoom()
        if self.executor is None:
            self._draw_text(out)
        else:  # a second, later patch: text re-layouts cost the browser ~60 ms
            self.doc.add_next_tick_callback(partial(self._draw_text, out))
        self.runs_done += 1
        self.last_redraw = time.perf_counter() - self.t_request
        n = sum(len(r.result.t) for r in out.runs.values())
        self.status.text = (f"run {self.runs_done}: {len(out.runs)} compensator(s), "
                            f"{n} logged samples, computed in {out.elapsed * 1e3:.0f} ms, "
                            f"sent {self.last_redraw * 1e3:.0f} ms after the change")

    def _draw_text(self, out):
        """The metrics table and the scenario text of ``out`` (after the plots)."""
        if out is not self.outcome:  # a newer run has been drawn meanwhile
            return
        self.table.text = _html_table(_s.metric_rows(out))
        try:
            self.toml.text = _s.toml_text(_s.scenario_doc(out.settings), out.settings.seed)
        except ModuleNotFoundError as exc:
            self.toml.text = f"({exc.name} is needed to write TOML: pip install '.[explore]')"

    def _apply_zoom(self):
        out = self.outcome
        text = self.w["zoom"].value.strip().lower()
        if text in ("", "auto"):
            z = 3.0 * out.ss_band if out is not None else 0.05
        else:
            z = _s.parse_value(text)
            if isinstance(z, bool) or not isinstance(z, (int, float)) or not z > 0 or \
                    not np.isfinite(z):
                self.message.text = html.escape(f"error plot half height: expected a "
                                                f"positive number or 'auto', got {text!r}")
                return
            z = float(z)
        if self.message.text.startswith("error plot half height"):
            self.message.text = ""
        self.figs[1].y_range.start, self.figs[1].y_range.end = -z, z

    def _export(self):
        """The export button: the figures take a second or two, so on the server they
        are drawn on the worker thread (after any computation under way)."""
        if self.outcome is None:
            self.export_div.text = "nothing to export yet"
            return
        if self.executor is None:
            self.export_div.text = self._export_work(self.outcome)
            return
        self.export_div.text = "exporting..."
        fut = self.executor.submit(self._export_work, self.outcome)

        def done(f):
            try:
                self.doc.add_next_tick_callback(partial(self._export_shown, f.result()))
            except Exception:  # noqa: BLE001 - the session was closed meanwhile
                pass

        fut.add_done_callback(done)

    def _export_shown(self, text):
        self.export_div.text = text

    def _export_work(self, outcome) -> str:
        try:
            files = _s.export(outcome, self.out_dir)
        except (ValueError, OSError, ModuleNotFoundError) as exc:
            return html.escape(f"export failed: {' '.join(str(exc).split())}")
        return "wrote " + ", ".join(html.escape(str(f)) for f in files)


def _html_table(cols: dict) -> str:
    """``{column: [cells]}`` as an HTML table (cells escaped)."""
    keys = list(cols)
    th = "".join(f'<th style="text-align:left;padding:2px 10px">{html.escape(k)}</th>'
                 for k in keys)
    body = []
    for i in range(len(cols[keys[0]])):
        bg = "#f4f4f4" if i % 2 else "#ffffff"
        tds = "".join(f'<td style="padding:2px 10px">{html.escape(str(cols[k][i]))}</td>'
                      for k in keys)
        body.append(f'<tr style="background:{bg}">{tds}</tr>')
    return (f'<table style="border-collapse:collapse;font-size:13px"><tr '
            f'style="border-bottom:1px solid #999">{th}</tr>{"".join(body)}</table>')


def make_app(settings=None, out_dir="nnbc-explore"):
    """The Bokeh :class:`~bokeh.application.Application` of the page."""
    from bokeh.application import Application
    from bokeh.application.handlers.function import FunctionHandler

    def setup(doc):
        Page(doc, settings, out_dir)

    return Application(FunctionHandler(setup))


def serve(settings=None, port: int = 5006, open_browser: bool = True,
          out_dir="nnbc-explore", on_start=None) -> None:
    """Serve the page on ``http://127.0.0.1:port/`` until interrupted.

    The compiled loop is loaded (and the settings checked) before the server starts, so the
    first page shows at once; a bad initial setting raises ``ValueError``."""
    os.environ["BOKEH_RESOURCES"] = "server"  # BokehJS from the package, never a CDN
    from bokeh.server.server import Server

    _s.compute(settings or _s.Settings())
    server = Server({"/": make_app(settings, out_dir)}, address="127.0.0.1", port=port,
                    allow_websocket_origin=[f"127.0.0.1:{port}", f"localhost:{port}"],
                    num_procs=1)
    server.start()
    url = f"http://127.0.0.1:{port}/"
    print(f"nnbc explore: serving {url} (Ctrl-C stops)", flush=True)
    if on_start is not None:
        on_start(url)
    if open_browser:
        server.io_loop.add_callback(server.show, "/")
    try:
        server.io_loop.start()
    finally:
        server.stop()

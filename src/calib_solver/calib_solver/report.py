"""Reports of a calibration: the residual table for the terminal and a self-contained HTML page."""

from __future__ import annotations

import base64
import html
import io
import math
import pathlib

import numpy as np

from autocal_core.calibration import Calibration

from .estimator import sensor_parameters

QUANTITIES = {"max_abs_residual": "largest absolute residual", "rms_residual": "RMS residual"}


def _array(value, shape):
    """A fit entry as a float array (None, missing or null entries as NaN), in memory or loaded."""
    if value is None:
        return np.full(shape, np.nan)
    return np.array(np.where(np.equal(np.array(value, dtype=object), None), np.nan, value),
                    dtype=float).reshape(shape)


def _number(value, digits=6):
    return "-" if value is None or not np.isfinite(value) else f"{value:.{digits}g}"


def residual_table(calibration: Calibration, quantity="max_abs_residual") -> str:
    """The source's table: one row per triad, sensor, x, y, z, unit."""
    if quantity not in QUANTITIES:
        raise ValueError(f"quantity {quantity!r}: allowed {', '.join(QUANTITIES)}")
    rows = [("sensor", "x", "y", "z", "unit")]
    for name, triad in calibration.triads.items():
        values = triad.fit.get(quantity)
        cells = [_number(float(v), 4) for v in _array(values, 3)]
        rows.append((name, *cells, triad.units))
    widths = [max(len(r[k]) for r in rows) for k in range(5)]
    lines = ["  ".join(cell.ljust(w) if k in (0, 4) else cell.rjust(w) for k, (cell, w) in
                       enumerate(zip(row, widths))).rstrip() for row in rows]
    return "\n".join(lines) + "\n"


def summary_text(calibration: Calibration) -> str:
    """Both residual tables and every flag, as the terminal shows them after a solve."""
    parts = []
    for quantity, title in QUANTITIES.items():
        parts.append(f"{title}:\n{residual_table(calibration, quantity)}")
    flags = [f"  {name}: {flag}" for name, t in calibration.triads.items() for flag in t.flags]
    if flags:
        parts.append("flags:\n" + "\n".join(flags) + "\n")
    return "\n".join(parts)


def _png(fig) -> str:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=72)
    return base64.b64encode(buffer.getvalue()).decode("ascii")


class _TriadFigure:
    """One 2 x 3 figure (per axis: error before/after against the reference, residual +- 2 sigma),
    built once and refilled for every triad: building axes is what makes matplotlib slow."""

    def __init__(self):
        import matplotlib
        matplotlib.use("Agg")
        from matplotlib.figure import Figure

        self.fig = Figure(figsize=(12, 6))
        axes = self.fig.subplots(2, 3, squeeze=False)
        self.top, self.bottom = axes[0], axes[1]
        self.before, self.after, self.points, self.bars = [], [], [], []
        for k in range(3):
            top, bottom = self.top[k], self.bottom[k]
            self.before.append(top.plot([], [], "o", color="tab:red", label="before (raw - reference)")[0])
            self.after.append(top.plot([], [], "s", color="tab:green", label="after (calibrated - reference)")[0])
            self.bars.append(bottom.vlines([], [], [], color="tab:blue", lw=1.2))
            self.points.append(bottom.plot([], [], "o", color="tab:blue", label="residual +- 2 sigma")[0])
            for ax in (top, bottom):
                ax.axhline(0, color="black", lw=0.5)
                ax.set_xlabel("step")
                ax.grid(alpha=0.3)
        self.top[0].legend(fontsize=7)
        self.bottom[0].legend(fontsize=7)
        self.fig.subplots_adjust(left=0.07, right=0.99, top=0.95, bottom=0.08, hspace=0.45, wspace=0.3)

    def render(self, name, triad):
        entries = triad.fit.get("residuals") or []
        steps = [str(e["step"]) for e in entries]
        ref = np.array([e["reference"] for e in entries], dtype=float).reshape(-1, 3)
        raw = np.array([e["raw"] for e in entries], dtype=float).reshape(-1, 3)
        res = np.array([e["residual"] for e in entries], dtype=float).reshape(-1, 3)
        sig = np.nan_to_num(np.array([_array(e.get("sigma"), 3) for e in entries], dtype=float).reshape(-1, 3))
        index = np.arange(len(entries))
        # At most a dozen step labels: text is the slow part of drawing.
        every = max(1, int(np.ceil(len(index) / 12)))
        for k, axis in enumerate("xyz"):
            self.before[k].set_data(index, raw[:, k] - ref[:, k])
            self.after[k].set_data(index, -res[:, k])
            self.points[k].set_data(index, res[:, k])
            self.bars[k].set_segments([((i, r - 2 * s), (i, r + 2 * s)) for i, r, s in zip(index, res[:, k], sig[:, k])])
            for ax, title in ((self.top[k], "error against reference"), (self.bottom[k], "residual")):
                ax.set_title(f"{name} {axis}: {title}")
                ax.set_ylabel(triad.units)
                ax.set_xticks(index[::every])
                ax.set_xticklabels(steps[::every], fontsize=7)
                ax.relim()   # lines only: the error bars' extent is added below
            for edge in (res[:, k] + 2 * sig[:, k], res[:, k] - 2 * sig[:, k]):
                self.bottom[k].update_datalim(np.column_stack([index, edge]))
            for ax in (self.top[k], self.bottom[k]):
                ax.autoscale_view()
        return _png(self.fig)


def _vector_row(label, values, sigmas, unit, scale=1.0):
    def cell(v, s):
        if v is None:
            return "-"
        text = _number(float(v) * scale)
        if s is not None and np.isfinite(s):
            text += f" &plusmn; {_number(float(s) * scale, 3)}"
        return text
    sigmas = sigmas if sigmas is not None else [None] * len(values)
    cells = "".join(f"<td>{cell(v, s)}</td>" for v, s in zip(values, sigmas))
    return f"<tr><th>{html.escape(label)}</th>{cells}<td>{html.escape(unit)}</td></tr>"


def nominal_axes_text(nominal):
    """How a module's raw axes sit in the unit, in words: 'raw x = +y, raw y = -x, raw z = +z'."""
    nominal = np.asarray(nominal, dtype=int)
    if np.array_equal(nominal, np.eye(3, dtype=int)):
        return "aligned with the unit's axes"
    parts = []
    for i in range(3):
        j = int(np.flatnonzero(nominal[i])[0])
        parts.append(f"raw {'xyz'[i]} = {'+' if nominal[i, j] > 0 else '-'}{'xyz'[j]}")
    return ", ".join(parts)


def _parameters_table(triad):
    fit = triad.fit
    rows = []
    if "bias" in fit:
        nominal = fit.get("nominal_axes")
        nominal = sensor_parameters(triad.matrix)[3] if nominal is None else nominal
        rows.append(f"<tr><th>nominal mounting</th><td colspan='4' style='text-align:left'>"
                    f"{html.escape(nominal_axes_text(nominal))} (misalignment below is relative to it)</td></tr>")
    if "bias" in fit:
        rows.append(_vector_row("bias", _array(fit["bias"], 3), _array(fit.get("bias_sigma"), 3), triad.units))
        rows.append(_vector_row("scale", _array(fit["scale"], 3), _array(fit.get("scale_sigma"), 3), "raw per true"))
        mis = _array(fit["misalignment"], (3, 3))
        mis_sig = _array(fit.get("misalignment_sigma"), (3, 3))
        for i, axis in enumerate("xyz"):
            others = [j for j in range(3) if j != i]
            label = f"misalignment {axis} towards {'/'.join('xyz'[j] for j in others)}"
            rows.append(_vector_row(label, [mis[i, j] for j in others] + [None],
                                    [mis_sig[i, j] for j in others] + [None], "mrad", 1e3))
    if triad.temperature is not None:
        rows.append(_vector_row(f"temperature coefficient (T0 {triad.temperature['reference']:.2f} degC)",
                                _array(triad.temperature["coefficient"], 3),
                                _array(triad.temperature.get("coefficient_sigma"), 3), f"{triad.units}/degC"))
    if triad.g_sensitivity is not None:
        sig = _array(fit.get("g_sensitivity_sigma"), (3, 3))
        for i, axis in enumerate("xyz"):
            rows.append(_vector_row(f"g-sensitivity of {axis} to f x/y/z", triad.g_sensitivity[i], sig[i],
                                    f"{triad.units}/g"))
    matrix = "".join("<tr>" + "".join(f"<td>{_number(float(v), 9)}</td>" for v in row) + "</tr>"
                     for row in triad.matrix)
    return (f"<table class='params'><tr><th></th><th>x</th><th>y</th><th>z</th><th>unit</th></tr>"
            f"{''.join(rows)}</table><p>Correction matrix (true = M [raw; 1]):</p>"
            f"<table class='matrix'>{matrix}</table>")


def _cell(value):
    """A value of the identity table: a mapping as a table of its own (options, source), else text."""
    if isinstance(value, dict):
        if not value:
            return "-"
        rows = "".join(f"<tr><th style='text-align:left'>{html.escape(str(k))}</th>"
                       f"<td style='text-align:left'>{_cell(v)}</td></tr>" for k, v in value.items())
        return f"<table>{rows}</table>"
    if isinstance(value, (list, tuple)):
        return html.escape(", ".join(str(v) for v in value)) or "-"
    return html.escape("-" if value is None or value == "" else str(value))


def html_report(calibration: Calibration) -> str:
    """A self-contained page: identity, residual tables, per-triad plots and parameters."""
    title = f"Calibration {calibration.unit or ''} {calibration.run or ''}".strip()
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>",
             "<style>body{font-family:sans-serif;margin:2em}table{border-collapse:collapse;margin:0.5em 0}"
             "td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}th{background:#eee}"
             ".flag{color:#a00}</style></head><body>",
             f"<h1>{html.escape(title)}</h1>",
             "<table>" + "".join(f"<tr><th>{html.escape(k)}</th><td style='text-align:left'>{_cell(v)}</td></tr>"
                                 for k, v in (("unit", calibration.unit), ("run", calibration.run),
                                              ("created", calibration.created),
                                              ("procedure", calibration.procedure.get("name", "")),
                                              ("procedure sha256", calibration.procedure.get("sha256", "")),
                                              ("source", calibration.source), ("options", calibration.options)))
             + "</table>"]
    for quantity, label in QUANTITIES.items():
        parts.append(f"<h2>{label}</h2><pre>{html.escape(residual_table(calibration, quantity))}</pre>")
    figure = None
    for name, triad in calibration.triads.items():
        parts.append(f"<h2>{html.escape(name)} ({triad.kind}, {triad.units})</h2>")
        for flag in triad.flags:
            parts.append(f"<p class='flag'>flag: {html.escape(flag)}</p>")
        parts.append(_parameters_table(triad))
        if triad.fit.get("residuals"):
            figure = figure or _TriadFigure()
            parts.append(f"<img alt='{html.escape(name)} observations and residuals' "
                         f"src='data:image/png;base64,{figure.render(name, triad)}'>")
    parts.append("</body></html>")
    return "\n".join(parts)


def write_html(calibration: Calibration, path) -> pathlib.Path:
    path = pathlib.Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(html_report(calibration))
    tmp.replace(path)
    return path


def truth_errors(triad, truth_matrix) -> list:
    """Each parameter of a fitted triad against the true correction matrix.

    A list of {parameter, estimate, truth, error, sigma, scale}: `scale` turns the values into
    the unit the parameter is shown in (mrad for misalignment).
    """
    fit = triad.fit
    # Both in the fit's nominal frame (the one its misalignment and sigmas are given in).
    e_bias, e_scale, e_mis, nominal = sensor_parameters(triad.matrix, fit.get("nominal_axes"))
    t_bias, t_scale, t_mis, _ = sensor_parameters(truth_matrix, nominal)
    sig_b = _array(fit.get("bias_sigma"), 3)
    sig_s = _array(fit.get("scale_sigma"), 3)
    sig_m = _array(fit.get("misalignment_sigma"), (3, 3))
    entries = [(f"bias {a} [{triad.units}]", e_bias[i], t_bias[i], sig_b[i], 1.0, i) for i, a in enumerate("xyz")]
    entries += [(f"scale {a}", e_scale[i], t_scale[i], sig_s[i], 1.0, i) for i, a in enumerate("xyz")]
    entries += [(f"misalignment {'xyz'[i]}{'xyz'[j]} [mrad]", e_mis[i, j], t_mis[i, j], sig_m[i, j], 1e3, i)
                for i in range(3) for j in range(3) if i != j]
    return [{"parameter": label, "estimate": float(est), "truth": float(tru), "error": float(est - tru),
             "sigma": float(sig), "scale": k, "axis": axis} for label, est, tru, sig, k, axis in entries]


def truth_z(calibration: Calibration, truth_triads, shared=frozenset()) -> list:
    """|error| / sigma of every parameter of every triad against the truth (truth_triads: name -> {matrix}),
    the axes in `shared` (shared_axes of the layout) left out: each physical estimate once. A parameter without
    a sigma counts as infinitely far."""
    return [abs(e["error"] / e["sigma"]) if e["sigma"] > 0 else math.inf
            for name, triad in calibration.triads.items()
            for e in truth_errors(triad, truth_triads[name]["matrix"]) if (name, e["axis"]) not in shared]


def shared_axes(layout) -> set:
    """(triad, axis index) of every triad axis that reads the same channel as that axis of an earlier triad of
    the layout (scc4: gyro_hi's x and z, which are gyro_lo's gyro1 and gyro4). That axis's parameters (its row
    of the matrix: bias, scale, misalignment) are near copies of the earlier triad's (they differ by the third
    channel's small share): a rule that counts estimates beyond k sigma counts each of them once."""
    seen, shared = set(), set()
    for name, triad in layout.triads.items():
        for axis, index in enumerate(triad.indices):
            key = (triad.kind, axis, index)
            if key in seen:
                shared.add((name, axis))
            seen.add(key)
    return shared


def truth_table(calibration: Calibration, truth_file) -> str:
    """Estimated parameters against the simulated rig's ground truth (truth_file, rig_sim's YAML).

    One row per triad and parameter: estimate, truth, error and error in sigma.
    """
    import yaml
    data = yaml.safe_load(pathlib.Path(truth_file).read_text()) or {}
    truth = data.get("triads") or {}
    rows = [("triad", "parameter", "estimate", "truth", "error", "error/sigma")]
    for name, triad in calibration.triads.items():
        if name not in truth or "matrix" not in truth[name]:
            continue
        for e in truth_errors(triad, truth[name]["matrix"]):
            k, sig = e["scale"], e["sigma"]
            ratio = f"{e['error'] / sig:+.2f}" if sig > 0 else "-"
            rows.append((name, e["parameter"], _number(e["estimate"] * k), _number(e["truth"] * k),
                         _number(e["error"] * k, 3), ratio))
    if len(rows) == 1:
        return "no triad of the calibration is in the ground truth\n"
    widths = [max(len(r[k]) for r in rows) for k in range(6)]
    return "\n".join("  ".join(c.ljust(w) if k < 2 else c.rjust(w) for k, (c, w) in enumerate(zip(r, widths))).rstrip()
                     for r in rows) + "\n"

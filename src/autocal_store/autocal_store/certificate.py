"""The calibration certificate: certificate.html (and certificate.pdf, printed by headless Chromium) in a run directory.

It states the unit, date, rig, procedure, the reference (table, local gravity, Earth rate),
every parameter with its expanded uncertainty (k = 2) from the budget of
autocal_store.uncertainty, the budget itself, and the verification result when there is one.
"""

from __future__ import annotations

import html
import math
import os
import pathlib
import shutil
import subprocess
import tempfile

from . import uncertainty

HTML_NAME = "certificate.html"
PDF_NAME = "certificate.pdf"
CHROMIUM = ("chromium", "chromium-browser", "google-chrome")
SHOW = {"accel": {"bias": (1000.0, "mg")}, "gyro": {"bias": (1.0, "deg/s")}}
CSS = """
body { font-family: "DejaVu Sans", Arial, sans-serif; font-size: 10pt; margin: 12mm; color: #111; }
h1 { font-size: 16pt; margin: 0 0 2mm 0; } h2 { font-size: 12pt; margin: 6mm 0 2mm 0; }
table { border-collapse: collapse; margin: 1mm 0 3mm 0; } td, th { border: 1px solid #999; padding: 1mm 2mm; }
th { background: #eee; text-align: left; } td.n { text-align: right; font-family: "DejaVu Sans Mono", monospace; }
.pass { color: #060; font-weight: bold; } .fail { color: #a00; font-weight: bold; } .small { font-size: 8pt; color: #444; }
"""


def _e(value):
    return html.escape(str(value))


def _fmt(value, digits=5):
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:.{digits}g}"


def _table(headers, rows):
    head = "".join(f"<th>{_e(h)}</th>" for h in headers) if any(headers) else ""
    body = "".join("<tr>" + "".join(c if c.startswith("<td") else f"<td>{_e(c)}</td>" for c in row) + "</tr>"
                   for row in rows)
    return f"<table>{f'<tr>{head}</tr>' if head else ''}{body}</table>"


def _n(text):
    return f'<td class="n">{_e(text)}</td>'


def _parameter_rows(name, triad, rig):
    fit = triad.fit
    rows = []
    for parameter in ("bias", "scale"):
        values, sigmas = fit.get(parameter), fit.get(parameter + "_sigma") or [None] * 3
        if values is None:
            continue
        factor, unit = SHOW.get(triad.kind, {}).get(parameter, (1e6, "ppm") if parameter == "scale" else (1.0, ""))
        for axis, (v, s) in enumerate(zip(values, sigmas)):
            big_u = uncertainty.expanded(s, triad.kind, parameter, rig)
            shown = (v - 1.0) * factor if parameter == "scale" else v * factor
            label = f"{parameter} {'xyz'[axis]}" + (" (deviation from 1)" if parameter == "scale" else "")
            rows.append([name, label, _n(_fmt(shown)), _n(_fmt(None if s is None else s * factor, 3)),
                         _n(_fmt(None if big_u is None else big_u * factor, 3)), unit])
    mis, mis_s = fit.get("misalignment"), fit.get("misalignment_sigma")
    if mis is not None:
        for i in range(3):
            for j in range(3):
                if i == j:
                    continue
                s = mis_s[i][j] if mis_s else None
                big_u = uncertainty.expanded(s, triad.kind, "misalignment", rig)
                rows.append([name, f"misalignment {'xyz'[i]}{'xyz'[j]}", _n(_fmt(mis[i][j] * 1e3)),
                             _n(_fmt(None if s is None else s * 1e3, 3)),
                             _n(_fmt(None if big_u is None else big_u * 1e3, 3)), "mrad"])
    return rows


def _budget_rows(rig):
    rows = []
    for kind in ("accel", "gyro"):
        for parameter in ("bias", "scale", "misalignment"):
            factor, unit = (SHOW[kind]["bias"] if parameter == "bias" else
                            ((1e6, "ppm") if parameter == "scale" else (1e3, "mrad")))
            for source, u in uncertainty.contributions(kind, parameter, rig).items():
                rows.append([kind, parameter, source, _n(_fmt(u * factor, 3)), unit])
    return rows


def _verification_html(verification):
    if verification is None:
        return "<p>Not verified yet: run <code>autocal verify --unit UNIT</code>.</p>"
    status = verification["status"]
    rows = []
    for name, t in verification["triads"].items():
        worst = " / ".join(_fmt(v, 3) for v in t.get("max_abs_residual", [])) or t.get("reason", "")
        rows.append([name, t["kind"], _n(worst), _n(_fmt(t["limit"], 3)), t["units"],
                     f'<td class="{t["status"].lower()}">{_e(t["status"])}</td>'])
    procedure = verification.get("procedure", {})
    return (f'<p>Verification run {_e(verification["run"])} ({_e(verification["time"])}), procedure '
            f'{_e(procedure.get("name", ""))} (sha256 {_e(procedure.get("sha256", "")[:16])}...), '
            f'result: <span class="{status.lower()}">{_e(status)}</span>.</p>'
            + _table(["triad", "kind", "max |residual| x / y / z", "limit", "units", "result"], rows))


def html_text(record, calibration, rig, verification=None):
    """The certificate's HTML for a stored calibration record and its value object."""
    procedure = calibration.procedure or {}
    reference = _table(["reference", "value"], [
        ["table", "two Newport URS150BPP rotary stages, ESP301 controller: absolute accuracy "
                  f"{rig.table_angle_accuracy_deg:g} deg, wobble {rig.table_wobble_deg:g} deg, "
                  f"rate error {rig.table_rate_error_relative:g} (relative)"],
        ["local gravity", f"1 g (local), known to {rig.gravity_relative:g} relative"],
        ["Earth rate", f"{uncertainty.EARTH_RATE_DEG_S:g} deg/s at latitude {rig.latitude_deg:g} deg, "
                       f"heading known to {rig.heading_deg:g} deg"],
        ["unit in fixture", f"aligned to {rig.fixture_alignment_deg:g} deg"],
    ])
    rows = []
    for name, triad in calibration.triads.items():
        rows.extend(_parameter_rows(name, triad, rig))
    parameters = _table(["triad", "parameter", "value", "1-sigma (fit)", "U (k = 2)", "unit"], rows)
    ident = _table(["", ""], [
        ["unit", record.unit], ["calibration run", record.run], ["date (UTC)", record.time[:19].replace("T", " ")],
        ["rig", record.rig], ["procedure", f"{procedure.get('name', '')} (sha256 {procedure.get('sha256', '')})"],
        ["software", record.software], ["status of the fit", record.status],
        ["temperature", "-" if record.temperature is None else f"{record.temperature:.1f} degC"]])
    return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>Calibration certificate {_e(record.unit)} {_e(record.run)}</title>
<style>{CSS}</style></head><body>
<h1>Calibration certificate</h1>
<p class="small">Inertial sensor unit calibrated on a two-axis rotary table by autocal. Parameters of the
sensor model raw = S true + bias (scale: sensitivity of each axis, misalignment: tilt of axis i towards
axis j); uncertainties are expanded (k = 2) from the fit's statistical sigma and the rig's budget below.</p>
{ident}
<h2>Reference</h2>{reference}
<h2>Parameters</h2>{parameters}
<h2>Uncertainty budget (1-sigma, added to the fit's sigma)</h2>
{_table(["kind", "parameter", "source", "1-sigma", "unit"], _budget_rows(rig))}
<h2>Verification</h2>{_verification_html(verification)}
</body></html>
"""


def find_chromium():
    for name in CHROMIUM:
        path = shutil.which(name)
        if path:
            return path
    return None


def print_pdf(html_file, pdf_file, timeout=120.0):
    """certificate.pdf from the HTML by headless Chromium's print-to-PDF; returns the path or raises OSError."""
    browser = find_chromium()
    if browser is None:
        raise OSError("no Chromium to print the PDF (apt-get install chromium)")
    pdf_file = pathlib.Path(pdf_file)
    with tempfile.TemporaryDirectory(prefix="autocal-chromium-") as profile:
        tmp = pdf_file.with_name(pdf_file.name + ".tmp.pdf")
        cmd = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--no-pdf-header-footer", "--no-first-run",
               "--disable-extensions", "--disable-background-networking", "--disable-component-update",
               f"--user-data-dir={profile}", f"--print-to-pdf={tmp}", pathlib.Path(html_file).resolve().as_uri()]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                              env={**os.environ, "HOME": profile})
        if done.returncode != 0 or not tmp.exists() or tmp.stat().st_size == 0:
            raise OSError(f"chromium could not print {html_file} (exit {done.returncode}): "
                          f"{(done.stderr.strip().splitlines() or [''])[-1]}")
        tmp.replace(pdf_file)
    return pdf_file


def write(run_dir, record, calibration, rig, verification=None, pdf=True):
    """certificate.html (and .pdf) into a run directory; returns (html path, pdf path or None, pdf error)."""
    run_dir = pathlib.Path(run_dir)
    html_file = run_dir / HTML_NAME
    tmp = html_file.with_name(HTML_NAME + ".tmp")
    tmp.write_text(html_text(record, calibration, rig, verification))
    tmp.replace(html_file)
    if not pdf:
        return html_file, None, None
    try:
        return html_file, print_pdf(html_file, run_dir / PDF_NAME), None
    except (OSError, subprocess.SubprocessError) as exc:
        return html_file, None, str(exc)

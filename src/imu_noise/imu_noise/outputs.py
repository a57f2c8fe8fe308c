"""The noise files of a NoiseResult: noise.yaml (every axis, SI and datasheet units), Kalibr's imu.yaml per IMU, noise.html with the plots."""

from __future__ import annotations

import base64
import html
import io
import pathlib

import numpy as np
import yaml

from imu_noise.fit import FLICKER

KALIBR_KEYS = ("accelerometer_noise_density", "accelerometer_random_walk", "gyroscope_noise_density",
               "gyroscope_random_walk", "update_rate", "rostopic")


def kalibr_imus(result):
    """{file name: Kalibr imu.yaml data} per IMU: the largest axis' figures (Kalibr takes one per sensor).

    Kalibr's random walk is the bias' diffusion, m/s^3/sqrt(Hz) and rad/s^2/sqrt(Hz): K of IEEE 952 in SI.
    """
    out = {}
    for sn in result.streams:
        s = sn.stream
        for name, (accel, gyro, topic) in (s.imus or {}).items():
            data = {}
            for kind, group in (("accelerometer", accel), ("gyroscope", gyro)):
                fits = [sn.fits[a] for a in s.groups[group].values()] if group else []
                fits = [f for f in fits if not isinstance(f, str)]
                data[f"{kind}_noise_density"] = float(max(f.white_noise.value for f in fits)) if fits else None
                data[f"{kind}_random_walk"] = float(max(f.random_walk.value for f in fits)) if fits else None
            data["update_rate"] = float(round(sn.deviation.rate_hz, 6))
            data["rostopic"] = topic
            out[name] = {k: data[k] for k in KALIBR_KEYS}
    return out


def write_outputs(result, out_dir):
    """Writes noise.yaml, imu.yaml (the first IMU; imu_<name>.yaml for each when several) and noise.html."""
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    path = out_dir / "noise.yaml"
    path.write_text(yaml.safe_dump(result.as_dict(), sort_keys=False, width=120))
    written.append(path)
    imus = kalibr_imus(result)
    header = "# Kalibr IMU noise file (autocal noise): SI units, the largest axis of each sensor\n"
    for i, (name, data) in enumerate(imus.items()):
        if i == 0:
            (out_dir / "imu.yaml").write_text(header + yaml.safe_dump(data, sort_keys=False))
            written.append(out_dir / "imu.yaml")
        if len(imus) > 1:
            (out_dir / f"imu_{name}.yaml").write_text(header + yaml.safe_dump(data, sort_keys=False))
            written.append(out_dir / f"imu_{name}.yaml")
    (out_dir / "noise.html").write_text(html_report(result))
    written.append(out_dir / "noise.html")
    return written


def _png(fig):
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=90)
    return base64.b64encode(buffer.getvalue()).decode("ascii")


def html_report(result):
    """One log-log plot per triad (every axis, 1-sigma intervals, the fitted lines) and the table of terms."""
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    data = result.as_dict()
    parts = [f"<html><head><meta charset='utf-8'><title>noise: {html.escape(result.bag)}</title>",
             "<style>body{font-family:sans-serif} td,th{padding:2px 8px;text-align:right} "
             "th{background:#eee}</style></head><body>",
             f"<h1>Noise of {html.escape(result.bag)}</h1>",
             f"<p>{html.escape(data['salvage'] or '')}</p>",
             "<p>Overlapping Allan deviation with 1-sigma intervals; lines: white noise (slope -1/2, N at 1 s), "
             "bias instability (flat, 0.664 B), random walk (slope +1/2, K at 3 s) and their sum. "
             "Fit: IEEE Std 952 terms by weighted least squares on the octave taus (docs/noise.md).</p>"]
    colours = {"x": "tab:red", "y": "tab:green", "z": "tab:blue"}
    for sn in result.streams:
        s, dev = sn.stream, sn.deviation
        entry = data["streams"][s.topic]
        parts.append(f"<h2>{html.escape(s.topic)}</h2><p>{entry['messages']} messages, {entry['duration_s']:.1f} s "
                     f"at {entry['rate_hz']:.3f} Hz, {entry['lost_frames']} frames lost"
                     + (f"; the recording moves: its longest rest analysed, {entry['rest_s'][0]:.1f} s to "
                        f"{entry['rest_s'][1]:.1f} s" if "rest_s" in entry else "") + "</p>")
        for group, axes in s.groups.items():
            kind = s.kinds[s.axes.index(next(iter(axes.values())))]
            unit = "m/s^2" if kind == "accel" else "rad/s"
            fig = Figure(figsize=(7.5, 4.8))
            ax = fig.add_subplot(1, 1, 1)
            for a, name in axes.items():
                c = s.axes.index(name)
                lo, hi = dev.interval(c)
                ax.errorbar(dev.tau, dev.adev[:, c], yerr=[dev.adev[:, c] - lo, hi - dev.adev[:, c]], fmt=".",
                            ms=3, color=colours[a], alpha=0.6, label=f"{a}: {name}")
                fit = sn.fits[name]
                if isinstance(fit, str):
                    continue
                t = dev.tau
                ax.loglog(t, fit.model_adev(t), "-", color=colours[a], lw=1)
                if fit.white_noise.value > 0:
                    ax.loglog(t, fit.white_noise.value / np.sqrt(t), ":", color=colours[a], lw=0.8)
                if fit.bias_instability.value > 0:
                    ax.loglog(t, np.full(len(t), FLICKER * fit.bias_instability.value), "--", color=colours[a], lw=0.8)
                if fit.random_walk.value > 0:
                    ax.loglog(t, fit.random_walk.value * np.sqrt(t / 3.0), "-.", color=colours[a], lw=0.8)
            ax.set_xscale("log")
            ax.set_yscale("log")
            finite = dev.adev[dev.adev > 0]
            if finite.size:
                ax.set_ylim(finite.min() / 3, finite.max() * 3)
            ax.set_xlabel("tau (s)")
            ax.set_ylabel(f"Allan deviation ({unit})")
            ax.set_title(f"{group} ({kind})")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=8)
            fig.tight_layout()
            parts.append(f"<h3>{html.escape(group)}</h3><img src='data:image/png;base64,{_png(fig)}'>")
            parts.append(_table(entry["groups"][group]))
    parts.append("</body></html>")
    return "\n".join(parts)


def _table(group):
    rows = ["<table><tr><th>axis</th><th>field</th><th>term</th><th>value (SI)</th><th>1-sigma</th>"
            "<th>datasheet</th><th>tau range (s)</th></tr>"]
    for a, entry in group.items():
        if "error" in entry:
            rows.append(f"<tr><td>{a}</td><td>{html.escape(entry['field'])}</td><td colspan=5>"
                        f"{html.escape(entry['error'])}</td></tr>")
            continue
        for key in ("white_noise", "bias_instability", "random_walk"):
            term = entry[key]
            si, ds = term["si"], term["datasheet"]
            span = si["tau_range_s"]
            span_text = f"{span[0]:.3g} .. {span[1]:.3g}" if span else "-"
            rows.append(f"<tr><td>{a}</td><td>{html.escape(entry['field'])}</td><td>{term['name']}</td>"
                        f"<td>{si['value']:.4g} {si['unit']}</td><td>{si['sigma']:.2g}</td>"
                        f"<td>{ds['value']:.4g} +/- {ds['sigma']:.2g} {ds['unit']}</td><td>{span_text}</td></tr>")
    rows.append("</table>")
    return "\n".join(rows)

"""autocal validate's predicted 1-sigma and autocal plan on the command line: outputs, and errors as one line with exit 2."""

import yaml

from test_autocal_cli import PROCEDURES, assert_clean_error, autocal


def sigmas(text, triad):
    """{parameter group and axis: sigma} of one triad's line of the printed prediction."""
    line = next(l for l in text.splitlines() if l.strip().startswith(f"{triad}:"))
    out = {}
    for part in line.split(":", 1)[1].split(";"):
        words = part.split()
        group = words[0]
        for axis, value in zip(words[2::2], words[3::2]):
            out[f"{group} {axis}"] = float(value)
    return out


def test_validate_prints_the_predicted_sigma_of_every_triad_and_parameter():
    done = autocal("validate", PROCEDURES / "six_position.yaml")
    assert done.returncode == 0, done.stderr
    assert "predicted 1-sigma" in done.stdout
    for triad in ("gyro_lo", "gyro_hi", "acc1", "acc2", "acc3", "acc4"):
        values = sigmas(done.stdout, triad)
        assert len(values) == 12 and all(v > 0 for v in values.values())
    # docs/estimation.md: six poses, sigma_b = sigma_a / sqrt(6) with sigma_a = 0.003 g / sqrt(2500) per window.
    assert abs(sigmas(done.stdout, "acc1")["bias x"] / (0.003 / 50 / 6 ** 0.5) - 1) < 0.02
    # The D04 gyro (gyro3, 0.14 deg/s) is the y axis of gyro_hi only.
    hi, lo = sigmas(done.stdout, "gyro_hi"), sigmas(done.stdout, "gyro_lo")
    assert hi["bias y"] > 2 * lo["bias y"] and hi["bias x"] == lo["bias x"]


def test_validate_with_a_noise_file_and_its_errors(tmp_path):
    noise = tmp_path / "noise.yaml"
    noise.write_text("accel: {density: 0.0004}\ngyro: {density: 0.004}\n")
    done = autocal("validate", PROCEDURES / "six_position.yaml", "--noise", noise)
    assert done.returncode == 0, done.stderr
    assert str(noise) in done.stdout
    # Long windows: Var(mean) = N^2 / (2 T), six 5 s poses: sigma_b = 0.0004 / sqrt(10) / sqrt(6).
    assert abs(sigmas(done.stdout, "acc1")["bias x"] / (0.0004 / 10 ** 0.5 / 6 ** 0.5) - 1) < 0.02
    noise.write_text("accel: {density: -1}\ngyro: 1\n")
    assert_clean_error(autocal("validate", PROCEDURES / "six_position.yaml", "--noise", noise),
                       str(noise), "accel.density", ">= 0")
    assert_clean_error(autocal("validate", PROCEDURES / "six_position.yaml", "--noise", tmp_path / "none.yaml"),
                       "none.yaml")


def test_plan_writes_a_procedure_that_validates_and_reaches_its_targets(tmp_path):
    targets = tmp_path / "targets.yaml"
    targets.write_text("latitude: 49.2\naccel: {bias: 5.0e-5, scale: 1.0e-4, misalignment: 0.1}\n"
                       "gyro: {bias: 1.0e-3, scale: 2.0e-4, misalignment: 0.2}\n"
                       "triads: {gyro_hi: {bias: 2.5e-3}}\n")
    out = tmp_path / "planned.yaml"
    done = autocal("plan", "--target", targets, "--out", out, timeout=600)
    assert done.returncode == 0, done.stderr
    assert out.exists() and f"{out}:" in done.stdout
    assert yaml.safe_load(out.read_text())["steps"][0] == {"command": "HOME"}
    checked = autocal("validate", out)
    assert checked.returncode == 0, checked.stderr
    for triad in ("acc1", "acc3", "gyro_lo", "gyro_hi"):
        got = sigmas(checked.stdout, triad)
        bias = {"acc1": 5e-5, "acc3": 5e-5, "gyro_lo": 1e-3, "gyro_hi": 2.5e-3}[triad]
        assert all(got[f"bias {a}"] <= bias * (1 + 1e-3) for a in "xyz"), (triad, got)
        assert all(v <= 0.1 * (1 + 1e-3) for k, v in got.items() if k.startswith("misalignment")
                   and triad.startswith("acc"))


def test_plan_errors_are_one_line(tmp_path):
    targets = tmp_path / "targets.yaml"
    targets.write_text("accel: {bias: 0}\n")
    assert_clean_error(autocal("plan", "--target", targets), str(targets), "accel.bias", "> 0")
    targets.write_text("triads: {nope: {bias: 1}}\n")
    assert_clean_error(autocal("plan", "--target", targets), "nope", "not a triad")
    assert_clean_error(autocal("plan", "--like", tmp_path / "none.yaml"), "none.yaml", "no such procedure")
    done = autocal("plan", "--like", "short.yaml", "--target", targets)
    assert done.returncode == 2 and "not allowed with" in done.stderr

"""Error model files that are not error models (bytes, text, truncated or mutated files): one ErrorModelError line."""

import pytest
import yaml
from hypothesis import HealthCheck, given, settings

from autocal_core.layout import load_layout
from input_mutations import assert_one_line, garbage_bytes, mutated_yaml, random_text
from rig_sim.error_model import ErrorModel, ErrorModelError, build_error_model, load_error_model
from rostest_support import ROOT

LAYOUT = load_layout(ROOT / "src" / "autocal_core" / "layouts" / "six_dof.yaml")
MODEL_FILE = ROOT / "src" / "rig_sim" / "config" / "error_model_six_dof.yaml"
VALID = yaml.safe_load(MODEL_FILE.read_text())
FIXTURE = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def _load(path):
    try:
        model = load_error_model(path, LAYOUT, seed=1)
    except ErrorModelError as err:
        assert_one_line(err, path)
        return err
    assert isinstance(model, ErrorModel)
    for name in LAYOUT.triads:
        assert model.correction(name).shape == (3, 4)
    return model


def test_the_shipped_model_loads():
    assert isinstance(_load(MODEL_FILE), ErrorModel)


@FIXTURE
@given(data=garbage_bytes())
def test_any_bytes_give_a_model_or_an_error_model_error(data, tmp_path):
    path = tmp_path / "model.yaml"
    path.write_bytes(data)
    _load(path)


@FIXTURE
@given(text=random_text())
def test_any_text_gives_a_model_or_an_error_model_error(text, tmp_path):
    path = tmp_path / "model.yaml"
    path.write_text(text)
    _load(path)


@FIXTURE
@given(text=mutated_yaml(VALID))
def test_a_mutated_model_is_valid_or_refused_in_one_line(text, tmp_path):
    path = tmp_path / "model.yaml"
    path.write_text(text)
    _load(path)


@pytest.mark.parametrize("content, reason", [
    (b"\x7fELF\x02\x01\x01\x00", "binary data (a NUL byte at offset 7), not an error model file"),
    (b"format: \xc3\x28\n", "not UTF-8 text (byte 0xc3 at offset 8)"),
    (b"format: autocal-error-model/1\nsensors: {a: [\n", "not valid YAML (line "),
])
def test_unreadable_files_are_named_with_the_reason(content, reason, tmp_path):
    path = tmp_path / "model.yaml"
    path.write_bytes(content)
    with pytest.raises(ErrorModelError) as err:
        load_error_model(path, LAYOUT)
    assert err.value.entry == "(file)" and reason in err.value.reason, str(err.value)


def _first_sensor(**changes):
    data = yaml.safe_load(MODEL_FILE.read_text())
    name = next(iter(data["sensors"]))
    data["sensors"][name].update(changes)
    return data, f"sensors.{name}"


@pytest.mark.parametrize("changes, entry, reason", [
    (dict(model=["m"]), ".model", "['m'] has no"),
    (dict(mounting=[["+x"], "+y", "+z"]), ".mounting", "must list the unit axis"),
    (dict(bias=[0, 0, 1e308]), ".bias[2]", "out of range [-1000000.0, 1000000.0]"),
    (dict(bias=[0, 0, 10 ** 400]), ".bias[2]", "must be a finite number"),
    (dict(scale=[0, "0.1", 0]), ".scale[1]", "'0.1' must be a finite number"),
    (dict(bias_tc=[0, True, 0]), ".bias_tc[1]", "True must be a finite number"),
])
def test_wrong_values_are_refused_by_entry(changes, entry, reason):
    data, sensor = _first_sensor(**changes)
    with pytest.raises(ErrorModelError) as err:
        build_error_model(data, LAYOUT, path="m.yaml")
    assert err.value.entry == sensor + entry and reason in err.value.reason, str(err.value)

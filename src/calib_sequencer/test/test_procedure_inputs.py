"""Procedure files that are not procedures (bytes, text, truncated or mutated files): a ProcedureError, nothing else.

A procedure error lists every issue (one line each, under one line naming the file); each issue is one line.
"""

import pathlib

import yaml
from hypothesis import HealthCheck, given, settings

from calib_sequencer.procedure import Procedure, ProcedureError, load, parse
from input_mutations import garbage_bytes, mutated_yaml, random_text

PROCEDURES = pathlib.Path(__file__).resolve().parents[1] / "procedures"
SIX = yaml.safe_load((PROCEDURES / "six_position.yaml").read_text())
FIXTURE = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def _check(error, source):
    lines = str(error).splitlines()
    assert lines[0].startswith(f"{source}: ") and len(lines) == 1 + len(error.issues), str(error)
    assert error.issues and all("\n" not in str(issue) for issue in error.issues)


def _parse(text):
    try:
        return parse(text, "bad.yaml")
    except ProcedureError as err:
        _check(err, "bad.yaml")
        return err


@FIXTURE
@given(data=garbage_bytes())
def test_any_bytes_give_a_procedure_or_a_procedure_error(data, tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_bytes(data)
    try:
        assert isinstance(load(path), Procedure)
    except ProcedureError as err:
        _check(err, path)


@settings(max_examples=300, deadline=None)
@given(text=random_text())
def test_any_text_gives_a_procedure_or_a_procedure_error(text):
    _parse(text)


@settings(max_examples=300, deadline=None)
@given(text=mutated_yaml(SIX))
def test_a_mutated_procedure_gives_a_procedure_or_a_procedure_error(text):
    _parse(text)


def test_binary_and_non_utf8_files_are_named_in_one_issue(tmp_path):
    for name, data in (("nul.yaml", b"name: x\x00\x01"), ("latin1.yaml", "name: caf\xe9".encode("latin-1"))):
        path = tmp_path / name
        path.write_bytes(data)
        try:
            load(path)
        except ProcedureError as err:
            _check(err, path)
            assert len(err.issues) == 1 and err.issues[0].field == "file"
        else:
            raise AssertionError(f"{name} was taken as a procedure")

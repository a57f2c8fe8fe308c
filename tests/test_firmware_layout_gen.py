"""The firmware's layout tables come from imu_bridge's layout files: the generator agrees with the loader and refuses bad board files."""

import pathlib
import re
import subprocess
import sys

import pytest
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[1]
FIRMWARE = ROOT / "firmware"
sys.path.insert(0, str(FIRMWARE / "tools"))
import gen_layout  # noqa: E402

from autocal_core.layout import load_layout  # noqa: E402

LAYOUTS = ROOT / "src" / "autocal_core" / "layouts"


@pytest.mark.parametrize("name", ["scc4", "six_dof", "scc4_crc"])
def test_tables_follow_the_layout_file(name):
    _, layout, modules, sources = gen_layout.load_board(FIRMWARE / "boards" / f"{name}.yaml")
    text = gen_layout.render([(name, layout, modules, sources)])
    reference = load_layout(LAYOUTS / f"{name}.yaml")
    fields = re.findall(r'\{"([\w.]+)", FW_KIND_(\w+), FW_SRC_\w+, \d+\}', text)
    assert fields == [(f.name, f.kind.upper()) for f in reference.fields]
    triads = re.findall(r'\{"(\w+)", FW_KIND_\w+, \{(\d+), (\d+), (\d+)\}\}', text)
    assert triads == [(t.name, *map(str, t.indices)) for t in reference.triads.values()]
    assert f"{reference.frame_length}, {1 if reference.crc else 0}}};" in text
    assert text.count("FW_SRC_CRC") == (1 if reference.crc else 0)
    ident = ", ".join(f"0x{b:02X}" for b in reference.frame_id)
    assert f"{name}_frame_id[] = {{{ident}}};" in text


def write_board(tmp_path, mutate):
    board = yaml.safe_load((FIRMWARE / "boards" / "scc4.yaml").read_text())
    mutate(board)
    path = tmp_path / "board.yaml"
    path.write_text(yaml.safe_dump(board))
    return path


@pytest.mark.parametrize("mutate,entry,words", [
    (lambda b: b.update(layout="scc5"), "layout", "known: scc4, scc4_crc, six_dof"),
    (lambda b: b["modules"]["m3"].update(variant="D03"), "modules.m3.variant", "allowed: D02, D04"),
    (lambda b: b["fields"].pop("acc2.y"), "fields", "missing: acc2.y"),
    (lambda b: b["fields"].update({"acc9.x": "m1.accel_x"}), "fields", "unknown: acc9.x"),
    (lambda b: b["fields"].update({"acc1.x": "m1.rate"}), "fields.acc1.x", "channel rate gives gyro"),
    (lambda b: b["fields"].update({"gyro1.rate": "m7.rate"}), "fields.gyro1.rate", "module one of m1, m2, m3, m4"),
    (lambda b: b["fields"].update({"gyro1.rate": "status"}), "fields.gyro1.rate", "kind other"),
])
def test_bad_board_files_are_refused_naming_file_and_entry(tmp_path, mutate, entry, words):
    path = write_board(tmp_path, mutate)
    with pytest.raises(gen_layout.BoardError) as err:
        gen_layout.load_board(path)
    message = str(err.value)
    assert message.startswith(f"{path}: {entry}:") and words in message


def test_a_board_does_not_wire_the_crc_field(tmp_path):
    board = yaml.safe_load((FIRMWARE / "boards" / "scc4_crc.yaml").read_text())
    board["fields"]["frame.crc"] = "zero"
    path = tmp_path / "board.yaml"
    path.write_text(yaml.safe_dump(board))
    with pytest.raises(gen_layout.BoardError) as err:
        gen_layout.load_board(path)
    assert str(err.value).startswith(f"{path}: fields.frame.crc:") and "not wired: remove it" in str(err.value)


def test_the_command_line_reports_errors_and_writes_nothing(tmp_path):
    path = write_board(tmp_path, lambda b: b["fields"].pop("gyro2.rate"))
    out = tmp_path / "fw_layouts.c"
    run = subprocess.run([sys.executable, str(FIRMWARE / "tools" / "gen_layout.py"), "--output", str(out), str(path)],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 1 and "missing: gyro2.rate" in run.stderr
    assert not out.exists()

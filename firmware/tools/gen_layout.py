#!/usr/bin/env python3
"""Generates the firmware's layout tables (fw_layouts.c) from the layout files (src/autocal_core/layouts) and the board files."""

import argparse
import pathlib
import sys

import yaml

ROOT = pathlib.Path(__file__).resolve().parents[2]
# One source of truth: the frame layout is read by the project's own loader (autocal_core.layout).
sys.path.insert(0, str(ROOT / "src" / "autocal_core"))
from autocal_core.layout import LayoutError, load_layout  # noqa: E402

LAYOUTS = ROOT / "src" / "autocal_core" / "layouts"
VARIANTS = {"D02": 0, "D04": 1}
CHANNELS = {  # module channel -> (C source, field kind it must feed)
    "rate": ("FW_SRC_GYRO_RATE", "gyro"),
    "gyro_temp": ("FW_SRC_GYRO_TEMP", "temp"),
    "accel_x": ("FW_SRC_ACCEL_X", "accel"),
    "accel_y": ("FW_SRC_ACCEL_Y", "accel"),
    "accel_z": ("FW_SRC_ACCEL_Z", "accel"),
    "accel_temp": ("FW_SRC_ACCEL_TEMP", "temp"),
}
SPECIAL = {"status": "FW_SRC_STATUS", "zero": "FW_SRC_ZERO"}
KIND = {"accel": "FW_KIND_ACCEL", "gyro": "FW_KIND_GYRO", "temp": "FW_KIND_TEMP", "other": "FW_KIND_OTHER",
        "crc": "FW_KIND_CRC"}
# Limits of fw/layout.h.
MAX_FIELDS, MAX_TRIADS, MAX_MODULES, MAX_FRAME_ID = 32, 8, 8, 16


class BoardError(ValueError):
    """An invalid board file: names the file, the entry and the reason."""

    def __init__(self, path, entry, reason):
        super().__init__(f"{path}: {entry}: {reason}")


def load_board(path, layouts_dir=LAYOUTS):
    """Reads a board file and its layout; returns (name, layout, modules, sources)."""
    path = pathlib.Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise BoardError(path, "(file)", f"cannot read: {exc}") from None
    if not isinstance(data, dict) or set(data) != {"layout", "modules", "fields"}:
        raise BoardError(path, "(top level)", "must be a mapping with exactly layout, modules, fields")
    name = data["layout"]
    layout_path = pathlib.Path(layouts_dir) / f"{name}.yaml"
    if not isinstance(name, str) or not layout_path.is_file():
        known = ", ".join(sorted(p.stem for p in pathlib.Path(layouts_dir).glob("*.yaml")))
        raise BoardError(path, "layout", f"{name!r} is not a layout in {layouts_dir} (known: {known})")
    layout = load_layout(layout_path)
    modules = data["modules"]
    if not isinstance(modules, dict) or not modules or len(modules) > MAX_MODULES:
        raise BoardError(path, "modules", f"must be a mapping of 1..{MAX_MODULES} modules")
    mods = []
    for i, (mname, m) in enumerate(modules.items()):
        entry = f"modules.{mname}"
        if not isinstance(m, dict) or set(m) != {"variant", "cs_gyro", "cs_accel"}:
            raise BoardError(path, entry, "must be {variant, cs_gyro, cs_accel}")
        if m["variant"] not in VARIANTS:
            raise BoardError(path, f"{entry}.variant", f"{m['variant']!r}; allowed: {', '.join(VARIANTS)}")
        for key in ("cs_gyro", "cs_accel"):
            if not isinstance(m[key], int) or isinstance(m[key], bool) or not 0 <= m[key] <= 255:
                raise BoardError(path, f"{entry}.{key}", f"{m[key]!r} must be an integer 0..255")
        mods.append((mname, VARIANTS[m["variant"]], m["cs_gyro"], m["cs_accel"]))
    index = {m[0]: i for i, m in enumerate(mods)}
    fields = data["fields"]
    if not isinstance(fields, dict):
        raise BoardError(path, "fields", "must be a mapping of field name -> module.channel, status or zero")
    crc = layout.crc
    if crc is not None and crc.name in fields:
        raise BoardError(path, f"fields.{crc.name}", "is the frame's checksum, written by the firmware, "
                                                     "not wired: remove it")
    wired = [f for f in layout.fields if f is not crc]
    missing = [f.name for f in wired if f.name not in fields]
    extra = [k for k in fields if k not in layout.field_names]
    if missing or extra:
        raise BoardError(path, "fields", f"must map every field of {layout_path} but its crc exactly once; "
                                         f"missing: {', '.join(missing) or '-'}; unknown: {', '.join(extra) or '-'}")
    sources = []
    for f in layout.fields:
        if f is crc:
            sources.append(("FW_SRC_CRC", 0))
            continue
        value, entry = fields[f.name], f"fields.{f.name}"
        if value in SPECIAL:
            if f.kind != "other":
                raise BoardError(path, entry, f"{value} can only feed a field of kind other, {f.name} is {f.kind}")
            sources.append((SPECIAL[value], 0))
            continue
        mname, _, channel = str(value).partition(".")
        if mname not in index or channel not in CHANNELS:
            raise BoardError(path, entry, f"{value!r}: expected <module>.<channel> with module one of "
                                          f"{', '.join(index)} and channel one of {', '.join(CHANNELS)}, "
                                          f"or {' or '.join(SPECIAL)}")
        source, kind = CHANNELS[channel]
        if kind != f.kind:
            raise BoardError(path, entry, f"channel {channel} gives {kind}, the field is {f.kind}")
        sources.append((source, index[mname]))
    if len(layout.fields) > MAX_FIELDS or len(layout.triads) > MAX_TRIADS or len(layout.frame_id) > MAX_FRAME_ID:
        raise BoardError(path, "layout", f"{name}: more fields/triads/frame-ID bytes than fw/layout.h allows")
    return name, layout, mods, sources


def c_string(text):
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def render(boards):
    out = ["/* Generated by firmware/tools/gen_layout.py from the layout and board files; do not edit. */",
           '#include <string.h>', '#include "fw/layout.h"', ""]
    names = []
    for name, layout, mods, sources in boards:
        cid = name
        names.append(cid)
        try:
            where = pathlib.Path(layout.path).resolve().relative_to(ROOT)
        except ValueError:
            where = pathlib.Path(layout.path).name
        out.append(f"/* {name}: {where} */")
        out.append(f"static const uint8_t {cid}_frame_id[] = {{{', '.join(f'0x{b:02X}' for b in layout.frame_id)}}};")
        out.append(f"static const fw_field_t {cid}_fields[] = {{")
        for f, (source, module) in zip(layout.fields, sources):
            out.append(f"    {{{c_string(f.name)}, {KIND[f.kind]}, {source}, {module}}},")
        out.append("};")
        out.append(f"static const fw_triad_t {cid}_triads[] = {{")
        for t in layout.triads.values():
            out.append(f"    {{{c_string(t.name)}, {KIND[t.kind]}, {{{', '.join(map(str, t.indices))}}}}},")
        out.append("};")
        out.append(f"static const fw_module_t {cid}_modules[] = {{")
        for mname, variant, csg, csa in mods:
            out.append(f"    {{{variant}, {csg}, {csa}}}, /* {mname} */")
        out.append("};")
        out.append(f"static const fw_layout_t {cid}_layout = {{")
        out.append(f"    {c_string(name)}, {cid}_frame_id, {len(layout.frame_id)}, {float(layout.rate_hz)!r}f,")
        out.append(f"    {len(layout.fields)}, {cid}_fields, {len(layout.triads)}, {cid}_triads,")
        out.append(f"    {len(mods)}, {cid}_modules, {layout.frame_length}, {1 if layout.crc else 0}}};")
        out.append("")
    out.append("const fw_layout_t *const fw_layouts[] = {" + ", ".join(f"&{n}_layout" for n in names) + "};")
    out.append(f"const size_t fw_layout_count = {len(names)};")
    out.append("")
    out.append("const fw_layout_t *fw_layout_find(const char *name)")
    out.append("{")
    out.append("    for (size_t i = 0; i < fw_layout_count; i++)")
    out.append("        if (strcmp(fw_layouts[i]->name, name) == 0)")
    out.append("            return fw_layouts[i];")
    out.append("    return NULL;")
    out.append("}")
    return "\n".join(out) + "\n"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--output", required=True, help="the C file to write")
    parser.add_argument("--layouts-dir", default=str(LAYOUTS))
    parser.add_argument("boards", nargs="+", help="board files (firmware/boards/*.yaml)")
    args = parser.parse_args(argv)
    try:
        boards = [load_board(b, args.layouts_dir) for b in args.boards]
    except (BoardError, LayoutError) as exc:
        print(f"gen_layout: {exc}", file=sys.stderr)
        return 1
    text = render(boards)
    out = pathlib.Path(args.output)
    if not out.is_file() or out.read_text() != text:  # unchanged output: no rebuild
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())

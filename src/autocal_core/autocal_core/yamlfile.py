"""Reading the project's YAML inputs: a file's text checked once, and the shape checks every validator uses.

Every input file (procedure, layout, rig parameters, error model, calibration, noise file) goes through
`read_text` and a loader from here, so binary garbage, non-UTF-8 text, a file too large to be a
configuration and YAML syntax errors all end in one `InputError` line that names the file.
"""

from __future__ import annotations

import math
import pathlib
import reprlib

import yaml

# A configuration file is a few kB; anything past this is not one (and would only be slow to refuse).
MAX_BYTES = 16 * 1024 * 1024


# Values quoted in messages: a line, not a dump (a 10 MB string or a list nested 10,000 deep is input too).
_BRIEF = reprlib.Repr()
_BRIEF.maxstring = _BRIEF.maxother = 60
_BRIEF.maxlevel, _BRIEF.maxlist, _BRIEF.maxtuple, _BRIEF.maxdict = 2, 4, 4, 3


def brief(value):
    """repr of a value from a file, cut to a short line."""
    try:
        return _BRIEF.repr(value)
    except (ValueError, RecursionError):  # an int beyond Python's digit limit, a structure too deep
        return f"<{type(value).__name__}>"


def key_text(key):
    """A mapping key as it appears in an entry name (triads.<key>): itself if a short string, else brief."""
    return key if isinstance(key, str) and len(key) <= 60 else brief(key)


def one_line(text):
    """A message as one line: line breaks from file contents (keys, names) are shown escaped."""
    return str(text).replace("\r", "\\r").replace("\n", "\\n")


def finite_number(value):
    """The float of a YAML number (int or float, not bool) if it is finite, else None."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        value = float(value)
    except OverflowError:  # an int beyond the float range
        return None
    return value if math.isfinite(value) else None


class InputError(ValueError):
    """A file input that cannot be used; the message names the file (source), the entry and what is wrong."""

    def __init__(self, source, reason):
        self.source = str(source)
        self.reason = reason
        super().__init__(one_line(f"{self.source}: {reason}"))


def read_text(path, what="file", max_bytes=MAX_BYTES):
    """The UTF-8 text of an input file, or InputError naming the file and why it cannot be read."""
    path = pathlib.Path(path)
    a_what = f"{'an' if what[:1] in 'aeiou' else 'a'} {what}"
    try:
        with open(path, "rb") as handle:
            data = handle.read(max_bytes + 1)
    except IsADirectoryError:
        raise InputError(path, f"is a directory, not {a_what}") from None
    except FileNotFoundError:
        raise InputError(path, f"cannot read the {what}: no such file") from None
    except OSError as exc:
        raise InputError(path, f"cannot read the {what}: {exc.strerror or exc}") from None
    if len(data) > max_bytes:
        raise InputError(path, f"larger than {max_bytes // (1024 * 1024)} MiB: not {a_what}")
    if b"\x00" in data:
        raise InputError(path, f"binary data (a NUL byte at offset {data.index(0)}), not {a_what}")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(path, f"not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}), "
                         f"not {a_what}") from None


class UniqueKeyLoader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
    """A safe YAML loader that refuses a key given twice (PyYAML would silently keep the last)."""


def _construct_mapping(loader, node, deep=False):
    seen = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            duplicate = key in seen
        except TypeError:  # an unhashable key (a list or mapping as key): refused by the constructor below
            duplicate = False
        if duplicate:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r}", key_node.start_mark)
        try:
            seen.add(key)
        except TypeError:
            pass
    return yaml.SafeLoader.construct_mapping(loader, node, deep)


UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def parse_yaml(text, source="<yaml>"):
    """The data of YAML text (duplicate keys refused), or InputError naming the source and the line."""
    try:
        return yaml.load(text, Loader=UniqueKeyLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise InputError(source, f"not valid YAML{where}: {problem}") from None
    except (ValueError, OverflowError, RecursionError) as exc:  # e.g. a timestamp out of range
        raise InputError(source, f"not valid YAML: {exc}") from None


def load_yaml(path, what="file"):
    """read_text then parse_yaml: the data of a YAML input file, or one InputError line."""
    return parse_yaml(read_text(path, what), str(path))


def mapping_problem(value, allowed, required=()):
    """Why a YAML entry is not a mapping with only the allowed keys and all the required ones (None: it is).

    Shared by the project's YAML validators (layouts, procedures, error models, rig parameters).
    """
    if not isinstance(value, dict):
        return f"must be a mapping, got {type(value).__name__}"
    unknown = sorted(key_text(k) for k in value if k not in allowed)
    if unknown:
        more = f" (and {len(unknown) - 5} more)" if len(unknown) > 5 else ""
        return f"unknown key(s) {', '.join(unknown[:5])}{more}; allowed: {', '.join(sorted(allowed))}"
    missing = [k for k in required if k not in value]
    if missing:
        return f"missing key(s) {', '.join(missing)}"
    return None

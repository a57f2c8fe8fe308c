"""Hypothesis strategies for broken input files: random bytes and text, truncations, one value made bad.

Shared by the property tests of every file parser (layout, calibration, observations, error model,
rig parameters): each must turn any of these into its own one-line error, never another exception.
"""

import copy
import math

import yaml
from hypothesis import strategies as st

# What a value in a file can wrongly be: non-finite, huge, the wrong type, absurdly long or deep.
BAD_VALUES = (
    float("nan"), float("inf"), float("-inf"), 1e308, -1e308, 10 ** 400, -(10 ** 30), 0, -1,
    True, False, None, "12", "1e400", "", "x" * 5000, "a\nb", [], {}, [1, 2, 3], {"a": 1},
    [[[[[[[[[[[[1]]]]]]]]]]]], ["x"] * 100,
)
# The same as YAML text spliced into a file: literals YAML itself turns into inf, huge ints, NUL-free junk.
BAD_SCALARS = ("1e400", "1.0e+400", "-1.0e+400", ".nan", ".inf", "9" * 400, "0x" + "f" * 300, "[", "{a: [", "&a [*a]",
               "!!binary AAAA", "!!python/object:os.system", "2001-02-30", "*undefined", "'unterminated")


def _paths(data, prefix=()):
    """Every (path, value) of nested dicts and lists, the root excluded."""
    items = data.items() if isinstance(data, dict) else enumerate(data) if isinstance(data, list) else ()
    for key, value in items:
        yield prefix + (key,), value
        yield from _paths(value, prefix + (key,))


def _set(data, path, value):
    target = data
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value


def _delete(data, path):
    target = data
    for key in path[:-1]:
        target = target[key]
    del target[path[-1]]


@st.composite
def mutated_data(draw, data):
    """A deep copy of data with one entry replaced by a bad value, deleted, or given a bad extra key."""
    data = copy.deepcopy(data)
    paths = [p for p, _ in _paths(data)]
    path = draw(st.sampled_from(paths))
    action = draw(st.sampled_from(("replace", "replace", "replace", "delete", "extra")))
    if action == "delete":
        _delete(data, path)
    elif action == "extra":
        parent = data
        for key in path[:-1]:
            parent = parent[key]
        if isinstance(parent, dict):
            parent[draw(st.sampled_from((7, None, "extra", "a\nb", "y" * 200)))] = 1
        else:
            parent.append(draw(st.sampled_from(BAD_VALUES)))
    else:
        _set(data, path, draw(st.sampled_from(BAD_VALUES)))
    return data


def dump(data):
    """YAML text of data (NaN and inf as .nan/.inf, as a hand-written file would have them)."""
    return yaml.safe_dump(data, sort_keys=False, allow_unicode=True)


@st.composite
def mutated_yaml(draw, data):
    """YAML text of a valid file made bad: one value changed, the text truncated, or junk spliced in."""
    text = dump(data)
    kind = draw(st.sampled_from(("data", "data", "truncate", "splice", "line")))
    if kind == "data":
        return dump(draw(mutated_data(data)))
    if kind == "truncate":
        return text[:draw(st.integers(0, len(text)))]
    if kind == "splice":
        at = draw(st.integers(0, len(text)))
        return text[:at] + draw(st.sampled_from(BAD_SCALARS)) + text[at:]
    # a line's value replaced by a YAML literal
    lines = text.splitlines(keepends=True)
    i = draw(st.integers(0, len(lines) - 1))
    head, sep, _ = lines[i].partition(": ")
    lines[i] = head + (sep or ": ") + draw(st.sampled_from(BAD_SCALARS)) + "\n"
    return "".join(lines)


@st.composite
def mutated_csv(draw, text):
    """CSV text of a valid file made bad: truncated, a cell replaced, a line dropped or doubled, junk spliced."""
    kind = draw(st.sampled_from(("truncate", "cell", "cell", "line", "splice")))
    if kind == "truncate":
        return text[:draw(st.integers(0, len(text)))]
    if kind == "splice":
        at = draw(st.integers(0, len(text)))
        return text[:at] + draw(st.sampled_from(("\r", "\n", ",", '"', "\u2028", "\ufeff", "x" * 200000))) + text[at:]
    lines = text.splitlines(keepends=True)
    i = draw(st.integers(0, len(lines) - 1))
    if kind == "line":
        return "".join(lines[:i] + lines[i + 1:]) if draw(st.booleans()) else "".join(lines[:i + 1] + lines[i:])
    cells = lines[i].rstrip("\n").split(",")
    j = draw(st.integers(0, len(cells) - 1))
    cells[j] = draw(st.sampled_from(("nan", "inf", "-inf", "1e400", "1e308", "-1e308", "9" * 5000, "", "x",
                                     "true", "1.5", "0", "-1", '"', '"a\nb"', "acc1 ", "\x7f")))
    lines[i] = ",".join(cells) + "\n"
    return "".join(lines)


def garbage_bytes():
    """Random bytes, and random bytes behind a valid-looking start (a file overwritten half-way)."""
    return st.one_of(st.binary(max_size=600),
                     st.tuples(st.sampled_from((b"format: ", b"step,kind", b"frame_id: ", b"rig_sim:\n")),
                               st.binary(max_size=300)).map(b"".join))


def random_text():
    """Random unicode text, YAML-ish and CSV-ish text among it."""
    return st.one_of(st.text(max_size=400),
                     st.lists(st.sampled_from(("a:", " ", "- ", "[", "]", "{", "}", ",", "\n", "  ", "1", "x",
                                               "&a", "*a", "!!", "'", '"', "#", "?", "|", ".nan", "1e400")),
                              max_size=60).map("".join))


def assert_one_line(error, source):
    """An error message a user sees: one line, naming the file."""
    message = str(error)
    assert "\n" not in message and "\r" not in message, message
    assert str(source) in message, message
    assert len(message) < 2000, message[:300]


def is_finite_number(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)

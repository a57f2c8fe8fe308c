"""Manual table goals from the page: the JSON bodies read and checked against the table node's limits before sending."""

import math

from rotary_table.limits import OutOfLimitsError

# Seconds the table node adds to a rotation's hold in its own wrap check (calib_sequencer.plan.Timing).
ROTATE_SLACK_S = 0.5


class ApiError(Exception):
    """A request the console refuses: HTTP status, a short error word and a one-line detail (JSON to the client)."""

    def __init__(self, status, error, detail, **extra):
        super().__init__(detail)
        self.status, self.error, self.detail, self.extra = status, error, detail, extra

    def body(self):
        return {"error": self.error, "detail": self.detail, **self.extra}


def _numbers(body, names, defaults=None):
    """The named finite numbers of a JSON object body; ApiError 400 naming the field otherwise."""
    if not isinstance(body, dict):
        raise ApiError(400, "bad_request", "the body must be a JSON object")
    defaults = defaults or {}
    unknown = sorted(set(body) - set(names))
    if unknown:
        raise ApiError(400, "bad_request", f"unknown field {unknown[0]!r} (allowed: {', '.join(names)})")
    values = {}
    for name in names:
        if name not in body:
            if name in defaults:
                values[name] = defaults[name]
                continue
            raise ApiError(400, "bad_request", f"field {name!r} is missing (a number)")
        value = body[name]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ApiError(400, "bad_request", f"field {name!r}: {value!r} is not a finite number")
        values[name] = float(value)
    return values


def _refused(exc):
    return ApiError(422, "limit", str(exc), limit=exc.limit)


def _limits_known(limits):
    if limits is None:
        raise ApiError(503, "no_limits", "the table node's limits are not known yet (is rotary_table running?)")


def check_move(body, limits):
    """{ia, oa, speed} -> (inner, outer, speed) of a move_to goal; 422 naming the limit when outside."""
    values = _numbers(body, ("ia", "oa", "speed"), {"speed": 0.0})
    _limits_known(limits)
    try:
        limits.check_move(values["ia"], values["oa"], values["speed"])
    except OutOfLimitsError as exc:
        raise _refused(exc) from None
    return values["ia"], values["oa"], values["speed"]


def check_rotate(body, limits, outer_wrap):
    """{rate_ia, rate_oa, time} -> (inner_rate, outer_rate, duration); checked from the current cable wrap."""
    values = _numbers(body, ("rate_ia", "rate_oa", "time"), {"rate_ia": 0.0, "rate_oa": 0.0, "time": 0.0})
    _limits_known(limits)
    if outer_wrap is None:
        raise ApiError(503, "no_table", "the table's state is not known yet: its cable wrap cannot be checked")
    try:
        limits.check_rotate(values["rate_ia"], values["rate_oa"], values["time"], outer_wrap, ROTATE_SLACK_S)
    except OutOfLimitsError as exc:
        raise _refused(exc) from None
    return values["rate_ia"], values["rate_oa"], values["time"]


def check_home(body):
    if body not in (None, {}):
        raise ApiError(400, "bad_request", "home takes no fields (send {})")

"""Who may do what: the token of a non-loopback bind, the Origin check, and the one client holding control."""

import hmac
import ipaddress
import os
import pathlib
import secrets
import threading
import time


def is_loopback(bind):
    if bind == "localhost":
        return True
    try:
        return ipaddress.ip_address(bind).is_loopback
    except ValueError:
        return False


def make_token(path):
    """A new token in a file only its owner may read (0600); returns the token."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    token = secrets.token_urlsafe(24)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(token + "\n")
    os.chmod(path, 0o600)
    return token


def read_token(path):
    return pathlib.Path(path).read_text().strip()


def token_ok(expected, authorization, cookie):
    """A request carries the token as `Authorization: Bearer <token>` or the console_token cookie."""
    if expected is None:
        return True
    given = cookie or ""
    if authorization and authorization.startswith("Bearer "):
        given = authorization[len("Bearer "):].strip()
    return bool(given) and hmac.compare_digest(given.encode(), expected.encode())


def origin_ok(origin, host, scheme="http"):
    """No Origin (a script) or the console's own; a page from anywhere else may not change anything."""
    return origin is None or origin == f"{scheme}://{host}"


class Control:
    """One client at a time holds control (manual moves, runs); any client may STOP.

    A client is the id the page gets as a cookie; control is free again when its holder releases
    it or has had no open WebSocket for `grace_s` seconds (its page was closed).
    """

    def __init__(self, grace_s=5.0, clock=time.monotonic):
        self._lock = threading.Lock()
        self._clock = clock
        self.grace_s = grace_s
        self.holder = None
        self._sockets = {}           # client -> open WebSockets
        self._gone_since = {}

    def _expire(self):
        holder = self.holder
        if holder is not None and self._sockets.get(holder, 0) == 0:
            since = self._gone_since.get(holder)
            if since is not None and self._clock() - since > self.grace_s:
                self.holder = None

    def acquire(self, client):
        """True when `client` holds control after the call (it was free, or already its own)."""
        with self._lock:
            self._expire()
            if self.holder in (None, client):
                self.holder = client
                self._gone_since.setdefault(client, self._clock())
                return True
            return False

    def release(self, client):
        with self._lock:
            if self.holder == client:
                self.holder = None

    def current(self):
        with self._lock:
            self._expire()
            return self.holder

    def opened(self, client):
        with self._lock:
            self._sockets[client] = self._sockets.get(client, 0) + 1
            self._gone_since.pop(client, None)

    def closed(self, client):
        with self._lock:
            self._sockets[client] = max(0, self._sockets.get(client, 0) - 1)
            if self._sockets[client] == 0:
                self._gone_since[client] = self._clock()

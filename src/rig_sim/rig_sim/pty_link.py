"""A serial pseudo-terminal behind a stable symlink, and the serving life cycle both emulators share."""

import os
import threading
import tty


def open_pty(link_path=None):
    """A raw pty (master non-blocking); with link_path, a symlink to its slave, replaced atomically.

    Returns (master fd, slave fd, slave name).
    """
    master, slave = os.openpty()
    tty.setraw(slave)  # no echo, no CR/LF translation before a client configures it
    os.set_blocking(master, False)
    slave_name = os.ttyname(slave)
    if link_path:
        tmp = f"{link_path}.tmp{os.getpid()}"
        if os.path.lexists(tmp):
            os.unlink(tmp)
        os.symlink(slave_name, tmp)
        os.replace(tmp, link_path)
    return master, slave, slave_name


def close_pty(master, slave, slave_name, link_path=None):
    """Closes both ends; removes the link only while it still points at this pty."""
    if link_path and os.path.islink(link_path) and os.readlink(link_path) == slave_name:
        os.unlink(link_path)
    for fd in (master, slave):
        if fd is not None:
            os.close(fd)


class PtyEmulator:
    """The life cycle both emulators share: a pty (behind link_path), one serving thread, start/stop/close.

    A subclass implements `_serve()`, which runs on the thread while `_running` is set and reads or
    writes `_master` (None while the port is away); `_starting()` runs after the pty opens and before
    the thread starts, `_stopped()` after the pty closes. An exception that ends `_serve()` is kept
    in `error` (the port stays open until stop(), so a client sees silence, not a vanished port).
    """

    thread_name = "pty-emulator"

    def __init__(self, link_path=None):
        self.link_path = str(link_path) if link_path else None
        self.error = None
        self._master = self._slave = None
        self._slave_name = None
        self._thread = None
        self._running = threading.Event()
        self._pty_lock = threading.Lock()

    def start(self):
        """Opens the pty, starts serving it, and returns the path clients open."""
        if self._thread is None:
            if self._master is None:
                self._open_pty()
            self._starting()
            self.error = None
            self._running.set()
            self._thread = threading.Thread(target=self._serve_and_keep_error, name=self.thread_name,
                                            daemon=True)
            self._thread.start()
        return self.path

    def stop(self):
        """Stops serving, closes the pty and removes the link (the thread gets 5 s to finish)."""
        self._running.clear()
        if self._thread is not None:
            self._thread.join(5.0)
            self._thread = None
        self._close_pty()
        self._stopped()

    def close(self):
        self.stop()

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop()

    @property
    def path(self):
        """The path clients open: link_path when given, else the pty's slave."""
        return self.link_path or self._slave_name

    @property
    def serving(self):
        """True while the serving thread runs (False before start, after stop or after an error)."""
        return self._thread is not None and self._thread.is_alive()

    def _starting(self):
        pass

    def _stopped(self):
        pass

    def _serve(self):
        raise NotImplementedError

    def _serve_and_keep_error(self):
        try:
            self._serve()
        except Exception as error:  # noqa: BLE001 - kept for stop()'s caller and tests to inspect
            self.error = error
            raise  # and reported on stderr by threading's excepthook, as before

    def _open_pty(self):
        with self._pty_lock:
            self._master, self._slave, self._slave_name = open_pty(self.link_path)

    def _close_pty(self):
        with self._pty_lock:
            close_pty(self._master, self._slave, self._slave_name, self.link_path)
            self._master = self._slave = None

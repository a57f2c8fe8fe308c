"""Node start by fork from a process that has the nodes' modules imported already (docs/contracts.md).

A node's executable spends about 0.4 s of CPU importing rclpy, numpy and the generated messages before it does
anything; five of them on two cores were most of `autocal calibrate --sim`'s start-up (README, "Where a run's
wall time goes"). The fork server imports them once, as the command starts, and forks each node from there:
the child sets up what its executable would have had (session, environment, arguments, working directory, log
as stdout and stderr, parent-death tie) and calls the node's `main`, the function its executable calls.

The server is single-threaded Python (the libraries it loads have idle threads of their own, tracing
listeners and BLAS workers; neither holds a lock at rest) and has not initialised ROS: each child makes its own
context and DDS participant from its own environment, as a node started by exec does.

Protocol, one JSON object a line: the command writes {"spawn": id, "target", "argv", "env", "cwd", "log"} and
{"signal": id, "number": n} on the server's stdin; the server writes {"spawned": id, "pid"} (or
{"spawned": id, "error"}) and {"exited": id, "code"} (Popen's returncode: negative for a signal) on its stdout.
The command does not wait for a start (the server may still be importing): it names the node by its id. The
server signals only a child it has not reaped, so a pid is never reused under a signal. At the end of its
stdin (the command gone, in any way) the server exits, and each child gets SIGTERM from its parent-death tie.
The server itself is tied to the command the same way (autocal_core.supervision).
"""

import json
import os
import select
import signal
import subprocess
import sys
import threading

# What each node's executable calls (src/<package>/scripts/<package>), in the order the graph starts them.
TARGETS = {
    "rig_sim": "rig_sim.node:main",
    "imu_bridge": "imu_bridge.node:main",
    "rotary_table": "rotary_table.node:main",
    "calib_solver": "calib_solver.node:main",
    "calib_sequencer": "calib_sequencer.node:main",
    "operator_console": "operator_console.node:main",
}
# What a server imports ahead: the nodes of a calibration (the console's is started by another command).
PRELOAD = tuple(target for package, target in TARGETS.items() if package != "operator_console")


# --- the server ---------------------------------------------------------------------------------

def _child(request, log, keep_out):
    """In the forked child: the node's process as its executable would have made it, then the node. Never returns."""
    code = 1
    try:
        os.setsid()
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.dup2(log, 1)
        os.dup2(log, 2)
        for fd in (null, log, *keep_out):
            os.close(fd)
        signal.set_wakeup_fd(-1)
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        # ps and /proc/<pid>/cmdline show the node's own command line (its executable, the run's files). Before
        # the environment changes: setproctitle takes its room from the process' first environment.
        import setproctitle
        setproctitle.setproctitle(" ".join(request["argv"]))
        os.chdir(request["cwd"])
        os.environ.clear()
        os.environ.update(request["env"])
        os.environ.pop("AUTOCAL_PARENT_PID", None)
        sys.argv = list(request["argv"])
        from autocal_core import supervision
        supervision.die_with_parent({supervision.PARENT_ENV: str(os.getppid())})
        module, function = request["target"].split(":")
        import importlib
        result = getattr(importlib.import_module(module), function)()
        code = result if isinstance(result, int) else (0 if result is None else 1)
    except SystemExit as stop:
        code = stop.code if isinstance(stop.code, int) else (0 if stop.code is None else 1)
        if not isinstance(stop.code, (int, type(None))):
            print(stop.code, file=sys.stderr)
    except KeyboardInterrupt:
        code = 130
    except BaseException:  # noqa: BLE001 - the node's failure, printed as Python prints it
        import traceback
        traceback.print_exc()
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)


def serve(preload):
    """The server's loop (python -m autocal.forkserver MODULE...): until the end of stdin.

    The modules are imported in their order, requests handled between two imports: a node whose module is
    in starts at once (its own module first, when not yet in), not after all of them.
    """
    from autocal_core import supervision
    supervision.die_with_parent()
    import importlib
    wake_r, wake_w = os.pipe2(os.O_NONBLOCK | os.O_CLOEXEC)
    signal.signal(signal.SIGCHLD, lambda *_: None)
    signal.set_wakeup_fd(wake_w)
    out = sys.stdout.buffer
    children = {}   # pid: the command's id of the node
    pending = [b""]

    def load(module):
        try:
            importlib.import_module(module)
        except Exception:  # noqa: BLE001 - the child imports it again and its log shows why it fails
            pass

    def reply(message):
        out.write(json.dumps(message).encode() + b"\n")
        out.flush()

    def reap():
        while children:
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                return
            if pid == 0:
                return
            reply({"exited": children.pop(pid), "code": os.waitstatus_to_exitcode(status)})

    def spawn(request):
        load(request["target"].split(":")[0])
        try:
            log = os.open(request["log"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC, 0o644)
            pid = os.fork()
        except OSError as exc:
            reply({"spawned": request["spawn"], "error": str(exc)})
            reply({"exited": request["spawn"], "code": 1})
            return
        if pid == 0:
            _child(request, log, (wake_r, wake_w))
        os.close(log)
        children[pid] = request["spawn"]
        reply({"spawned": request["spawn"], "pid": pid})

    def handle(timeout):
        """One wait for a request or a child's end (timeout None: for ever); False at the end of stdin."""
        ready, _, _ = select.select([0, wake_r], [], [], timeout)
        if wake_r in ready:
            try:
                while os.read(wake_r, 512):
                    pass
            except BlockingIOError:
                pass
        reap()
        if 0 not in ready:
            return True
        data = os.read(0, 65536)
        if not data:
            return False
        pending[0] += data
        *lines, pending[0] = pending[0].split(b"\n")
        for line in filter(None, lines):
            request = json.loads(line)
            if "spawn" in request:
                spawn(request)
            elif "signal" in request:
                for pid, ident in children.items():
                    if ident == request["signal"]:
                        os.kill(pid, request["number"])
        return True

    for module in preload:
        if not handle(0):
            break
        load(module)
    else:
        while handle(None):
            pass
    # The command is done with it: no teardown of the modules (a fifth of a second), the children keep theirs.
    out.flush()
    os._exit(0)


# --- the command's side -------------------------------------------------------------------------

class ForkServerError(OSError):
    """The fork server could not start a node or has ended."""


class Node:
    """A node process started by the fork server, with the part of Popen's interface the graph uses."""

    def __init__(self, server, ident, package):
        self._server = server
        self.ident = ident
        self.package = package
        self.error = None     # why the server could not start it
        self._pid = None
        self.returncode = None

    @property
    def pid(self):
        """The node's process id, once the server has started it (ForkServerError when it could not)."""
        with self._server.changed:
            self._server.changed.wait_for(lambda: self._pid is not None or self.returncode is not None, 30.0)
        if self._pid is None:
            raise ForkServerError(f"{self.package} was not started: {self.error or 'no answer from the fork server'}")
        return self._pid

    def poll(self):
        return self.returncode

    def wait(self, timeout=None):
        with self._server.changed:
            if not self._server.changed.wait_for(lambda: self.returncode is not None, timeout):
                raise subprocess.TimeoutExpired(self.package, timeout)
        return self.returncode

    def send_signal(self, number):
        if self.returncode is None:
            self._server.send({"signal": self.ident, "number": int(number)})

    def kill(self):
        self.send_signal(signal.SIGKILL)


class ForkServer:
    """The command's handle on one fork server. Start it from the thread that lives as long as the command (the
    main thread): the server's parent-death signal comes when that thread ends."""

    def __init__(self, preload=PRELOAD, env=None):
        env = dict(os.environ if env is None else env)
        env["AUTOCAL_PARENT_PID"] = str(os.getpid())
        modules = ["setproctitle", *(target.split(":")[0] for target in preload)]
        # -P: the working directory is not put first on sys.path (-m would: a folder there named like a module
        # would shadow it); the nodes import what their executables would import.
        self.process = subprocess.Popen([sys.executable, "-P", "-u", "-m", "autocal.forkserver", *modules],
                                        stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env,
                                        start_new_session=True)
        self.changed = threading.Condition()
        self._lock = threading.Lock()
        self._nodes = {}
        self._ended = False
        self._reader = threading.Thread(target=self._read, name="forkserver-reader", daemon=True)
        self._reader.start()

    def send(self, message):
        with self._lock:
            try:
                self.process.stdin.write(json.dumps(message).encode() + b"\n")
                self.process.stdin.flush()
            except (BrokenPipeError, ValueError) as exc:
                raise ForkServerError(f"the fork server has ended: {exc}") from None

    def _read(self):
        for line in self.process.stdout:
            message = json.loads(line)
            with self.changed:
                if "spawned" in message:
                    node = self._nodes[message["spawned"]]
                    node._pid, node.error = message.get("pid"), message.get("error")
                elif "exited" in message:
                    self._nodes[message["exited"]].returncode = message["code"]
                self.changed.notify_all()
        # The server is gone: its children get SIGTERM from their tie. They count as ended by it.
        with self.changed:
            self._ended = True
            for node in self._nodes.values():
                if node.returncode is None:
                    node.returncode = -signal.SIGTERM
            self.changed.notify_all()

    def spawn(self, package, argv, env, log):
        """The node of package (TARGETS) started with argv (argv[0]: its executable), env, its output to log;
        returns at once (the server may still be importing the nodes' modules)."""
        with self.changed:
            if self._ended:
                raise ForkServerError(f"the fork server has ended (exit {self.process.poll()}): cannot start {package}")
            node = Node(self, len(self._nodes) + 1, package)
            self._nodes[node.ident] = node
        self.send({"spawn": node.ident, "target": TARGETS[package], "argv": [str(a) for a in argv],
                   "env": dict(env), "cwd": os.getcwd(), "log": str(log)})
        return node

    def close(self, timeout=5.0):
        """The server ends (its stdin closed); a child still running gets SIGTERM from its tie."""
        try:
            self.process.stdin.close()
        except OSError:
            pass
        try:
            self.process.wait(timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        self._reader.join(timeout)


def preload_for(package):
    """What a server started for `package` imports: a rig's node first, the rest of the rig's after it; any other
    (the console) its own only."""
    first = TARGETS[package]
    return (first, *(t for t in PRELOAD if t != first)) if first in PRELOAD else (first,)


_early = None


def start_early(argv):
    """A fork server started by the autocal executable before its own imports, for a command that will start
    the rig's nodes (`calibrate`): the server's imports then run beside the command's on the other core.
    The graph takes it (take()); a command that ends before is its end too."""
    global _early
    if len(argv) > 1 and argv[1] == "calibrate" and not {"-h", "--help", "--attach"} & set(argv):
        try:
            _early = ForkServer()
        except OSError:
            _early = None


def take():
    """The server start_early() started (None without one); the caller owns it from then on."""
    global _early
    server, _early = _early, None
    return server


if __name__ == "__main__":
    serve(sys.argv[1:])

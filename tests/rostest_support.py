"""Shared test support: ROS environment, node processes that always get cleaned up, waiting."""

import os
import pathlib
import signal
import subprocess
import threading
import time

from autocal_core import dds

ROOT = pathlib.Path(__file__).resolve().parents[1]
DDS_PROFILE = ROOT / "src" / "autocal" / "config" / "fastdds_localhost.xml"


_HELD_DOMAINS = []


def free_domain():
    """A ROS domain no other autocal shell or run holds (tools/env.sh's lock files), held by this process."""
    import fcntl
    import random

    directory = pathlib.Path("/tmp/autocal-domains")
    directory.mkdir(exist_ok=True)
    # 1..101 only: higher domains' DDS ports are in the ephemeral port range (tools/env.sh).
    for domain in random.sample(range(1, 102), 101):
        handle = open(directory / f"{domain}.lock", "a")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _HELD_DOMAINS.append(handle)
        return domain
    raise RuntimeError("no free ROS domain among 1..101")


def ros_environment(domain_id=None):
    """The environment every node of a test runs in: loopback-only DDS, this run's domain."""
    env = dict(os.environ)
    env["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(DDS_PROFILE)
    env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(DDS_PROFILE)
    # LOCALHOST discovery range makes rmw_fastrtps bind every interface despite the profile.
    env.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
    env.pop("ROS_STATIC_PEERS", None)
    env["ROS_DOMAIN_ID"] = str(domain_id if domain_id is not None else os.environ["ROS_DOMAIN_ID"])
    env["PYTHONUNBUFFERED"] = "1"
    return env


def executable(package, name=None):
    """The node executable exactly where `ros2 run PACKAGE NAME` would find it."""
    from ament_index_python.packages import get_package_prefix

    path = pathlib.Path(get_package_prefix(package), "lib", package, name or package)
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f"{path} is not an executable")
    return path


def wait_for(predicate, timeout, interval=0.02, message="condition", processes=()):
    """Polls predicate until it returns something truthy; raises TimeoutError after timeout s.

    Fails at once, with the process's output, when one of `processes` has ended.
    """
    deadline = time.monotonic() + timeout
    while True:
        for proc in processes:
            if not proc.alive():
                raise RuntimeError(f"{proc.command[0]} ended with {proc.process.returncode} while waiting "
                                   f"for {message}:\n{proc.output()[-3000:]}")
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout} s waiting for {message}")
        time.sleep(interval)


def call_until_answered(client, request, timeout=30.0, processes=()):
    """The answer of a service that only reads (GetParameters, say) or does the same when asked twice (setting a
    parameter to one value, reloading one file, a stop), asked again each second until it comes.

    client.service_is_ready() sees the server from this side only: a server that has not yet matched the
    new client's reader sends its answer into the void (seen on a loaded machine: no answer in 30 s). Asking
    such a service again changes nothing; a late first answer is as good as the next.
    """
    deadline = time.monotonic() + timeout
    while True:
        future = client.call_async(request)
        try:
            wait_for(future.done, min(1.0, max(deadline - time.monotonic(), 0.0)), message="an answer",
                     processes=processes)
            return future.result()
        except TimeoutError:
            if time.monotonic() > deadline:
                raise TimeoutError(f"no answer of {client.srv_name} in {timeout} s") from None


def stop_spinning(executor, thread, timeout=5.0):
    """Shuts a test's executor down and waits for the thread that spun it to leave, before its nodes and its
    context go: a thread still in spin() when the ros_context fixture destroys the context raises
    InvalidHandle from context.ok() (a warning of the test that follows), and destroying a node under a
    spinning executor can deadlock rclpy. A thread that does not leave is an error of the test."""
    executor.shutdown(timeout_sec=timeout)
    thread.join(timeout)
    if thread.is_alive():
        raise RuntimeError(f"the test's executor did not stop spinning within {timeout:g} s")


def wait_until_answering(node, client, server_node, timeout=30.0, processes=()):
    """A service client (of node, spinning elsewhere) whose server has matched it: the first answer reaches it.

    client.service_is_ready() sees the server from this side only; a server that answers at once (a refusal)
    before it has matched the client's response reader sends the answer into the void (seen in the suite's
    soak: calibration/solve refusing a bad file, no answer in 60 s). Like wait_until_served: a client made
    after `client` asks the server node's list_parameters (read-only) until answered; its discovery data
    come after the client's, in order, so by then the server has matched this node's earlier endpoints.
    """
    from rcl_interfaces.srv import ListParameters
    wait_for(client.service_is_ready, timeout, message=client.srv_name, processes=processes)
    probe = node.create_client(ListParameters, f"{server_node}/list_parameters")
    try:
        wait_for(probe.service_is_ready, timeout, message=probe.srv_name, processes=processes)
        call_until_answered(probe, ListParameters.Request(), timeout, processes)
    finally:
        node.destroy_client(probe)


def wait_until_served(node, client, name, timeout=30.0):
    """An action server that client (of node, spinning elsewhere) may send a goal to: discovered, and matched
    with this node's endpoints.

    client.wait_for_server() sees the server's endpoints from this side only; a server that has not yet matched
    the client's readers sends its answer into the void (a goal accepted that the client never hears of: seen
    once on a loaded machine). A service client made after `client` asks the server's cancel service about an
    unknown goal until it is answered (call_until_answered): a participant's discovery data arrive in order,
    so by then the server has matched every endpoint this node made before the probe.
    """
    import uuid
    from action_msgs.srv import CancelGoal
    assert client.wait_for_server(timeout_sec=timeout), f"no {name} action server"
    probe = node.create_client(CancelGoal, f"{name}/_action/cancel_goal")
    request = CancelGoal.Request()
    request.goal_info.goal_id.uuid = list(uuid.uuid4().bytes)
    try:
        call_until_answered(probe, request, timeout)
    finally:
        node.destroy_client(probe)


class NodeProcess:
    """A node started as its own process (as `ros2 run` would); always ended on close()."""

    def __init__(self, package, args=(), name=None, env=None, log_dir=None, command=None):
        self.command = command or [str(executable(package, name)), *map(str, args)]
        if env is None:
            # The package's own node gets the lease autocal gives it (autocal_core.dds); another command
            # (a test's goal sender, an echo node) the profile's own.
            env = ros_environment() if command else dds.environment_for(package, ros_environment())
        self.log_path = pathlib.Path(log_dir or "/tmp") / f"{name or package}-{os.getpid()}-{time.monotonic_ns()}.log"
        self._log = open(self.log_path, "wb")
        self.process = subprocess.Popen(
            self.command, env=env, stdout=self._log, stderr=subprocess.STDOUT,
            start_new_session=True)

    @property
    def pid(self):
        return self.process.pid

    def output(self):
        self._log.flush()
        return self.log_path.read_text(errors="replace")

    def alive(self):
        return self.process.poll() is None

    def close(self, timeout=10.0):
        """SIGINT first (the node's own shutdown path), SIGKILL if it does not end in time."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(5)
        self._log.close()
        return self.process.returncode

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class Spinning:
    """Nodes spun by a multi-threaded executor in a thread of its own (a test's server and client side by side);
    close() shuts the executor down. Use as a context manager."""

    def __init__(self, context, *nodes, threads=4):
        from autocal_core.executors import ThreadedExecutor
        self.executor = ThreadedExecutor(num_threads=threads, context=context)
        for node in nodes:
            self.executor.add_node(node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def close(self, timeout=5.0):
        stop_spinning(self.executor, self.thread, timeout)

    def __enter__(self):
        return self

    def __exit__(self, *_):
        self.close()


class HeldFirst:
    """A service in a node of its own that keeps its first request unanswered until close() (its answer lost, as
    Fast DDS drops one sent before the server has matched the client) and answers the others at once.

    answer(request, response) fills a response; `requests` and `answered` count them (under `lock`).
    """

    def __init__(self, context, srv_type, name, answer, node_name, **node_options):
        from rclpy.callback_groups import ReentrantCallbackGroup
        from rclpy.node import Node
        self.node = Node(node_name, context=context, **node_options)
        self._answer = answer
        self.release = threading.Event()
        self.requests = self.answered = 0
        self.lock = threading.Lock()
        self.service = self.node.create_service(srv_type, name, self._serve, callback_group=ReentrantCallbackGroup())
        self.spinning = Spinning(context, self.node, threads=4)

    def _serve(self, request, response):
        with self.lock:
            self.requests += 1
            first = self.requests == 1
        if first:
            self.release.wait(120)
        response = self._answer(request, response)
        with self.lock:
            self.answered += 1
        return response

    def restart_counts(self):
        """The counts from zero: the next request is held as the first was (the first is held still)."""
        with self.lock:
            self.requests = self.answered = 0

    def close(self):
        # The held requests answered before the service goes (their answers find no request: ignored).
        self.release.set()
        wait_for(lambda: self.answered >= self.requests, 10, message="the held requests answered")
        self.spinning.close()
        self.node.destroy_service(self.service)
        self.node.destroy_node()


def children(pid):
    """Live (not zombie) process ids whose parent is pid (from /proc)."""
    found = []
    for entry in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{entry}/stat") as handle:
                fields = handle.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            found.append(int(entry))
    return found


def alive(pid):
    """True while a process exists and has not ended (a zombie has)."""
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def command_line(pid):
    """A process' command line as ps shows it ("" once it has gone)."""
    try:
        return pathlib.Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
    except OSError:
        return ""


def graph_processes(pid):
    """(nodes, fork servers) the autocal command `pid` runs: its fork servers (autocal/forkserver.py) and their
    children, and any other child of the command, as pids; nodes by their executable's name."""
    nodes, servers = {}, []
    for child in children(pid):
        if "autocal.forkserver" in command_line(child):
            servers.append(child)
            nodes.update({node: command_line(node).split(" ")[0].rsplit("/", 1)[-1] for node in children(child)})
        else:
            nodes[child] = command_line(child).split(" ")[0].rsplit("/", 1)[-1]
    return nodes, servers


def processes_mentioning(text):
    """Pids of live processes whose command line contains text (the run's scratch directory)."""
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            cmdline = pathlib.Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if text in cmdline:
            found.append(int(pid))
    return found


def scratch_directory(text):
    """The command's scratch directory (its node logs are in <scratch>/logs), from its first line."""
    line = next(line for line in text.splitlines() if "node logs in " in line)
    return str(pathlib.Path(line.split("node logs in ")[1].rstrip(")")).parent)


class Command:
    """The autocal command as a process whose output lines are collected as they come."""

    def __init__(self, *args, cwd, env=None, sigint_ignored=False):
        # sigint_ignored: started as a script's background job is (SIGINT ignored, inherited).
        self.process = subprocess.Popen([str(executable("autocal")), *map(str, args)], env=env or ros_environment(),
                                        cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                        stdin=subprocess.DEVNULL, start_new_session=True,
                                        preexec_fn=(lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
                                        if sigint_ignored else None)
        self.lines = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.process.stdout:
            self.lines.append(line.rstrip("\n"))

    @property
    def text(self):
        return "\n".join(self.lines)

    def wait(self, timeout):
        self.process.wait(timeout)
        self._reader.join(5)
        return self.process.returncode

    def kill(self):
        if self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait(10)

    def interrupt(self, timeout=30):
        """Ctrl-C, as an operator ends `autocal up` or `console` (it stops its graph); killed if it does not end."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                pass
        self.kill()


def run_directory(text):
    lines = [line for line in text.splitlines() if line.startswith("run directory: ")]
    assert lines, text
    return pathlib.Path(lines[-1].split(": ", 1)[1])

"""The whole-graph runner: starts the rig's node executables as `ros2 run` would and ends them."""

import os
import pathlib
import signal
import subprocess
import time

from ament_index_python.packages import PackageNotFoundError, get_package_prefix, get_package_share_directory
from autocal import forkserver
from autocal_core import dds, supervision

# Start order: the simulator first (its links must exist before the drivers open them).
NODES = ("rig_sim", "imu_bridge", "rotary_table", "calib_solver", "calib_sequencer")


class GraphError(RuntimeError):
    """A node could not be started or ended while starting."""


def dds_profile():
    """The Fast DDS profile of every node: AUTOCAL_DDS_PROFILE (a lab profile, `autocal lab-profile`), else the
    loopback-only one the project ships."""
    chosen = os.environ.get("AUTOCAL_DDS_PROFILE")
    if chosen:
        return pathlib.Path(chosen)
    return pathlib.Path(get_package_share_directory("autocal"), "config", "fastdds_localhost.xml")


def dds_environment(domain_id=None):
    """The environment of every node: the project's Fast DDS profile (loopback only unless a lab profile is
    chosen) and the given (or current) domain."""
    env = dict(os.environ)
    profile = dds_profile()
    env["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(profile)
    # With LOCALHOST, rmw_fastrtps binds every interface despite the profile.
    env.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
    env.pop("ROS_STATIC_PEERS", None)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("ROS_DOMAIN_ID", "0")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def node_executable(package):
    """`<prefix>/lib/<package>/<package>`, where `ros2 run` finds it."""
    try:
        path = pathlib.Path(get_package_prefix(package), "lib", package, package)
    except PackageNotFoundError as exc:
        raise GraphError(f"package {package} is not installed (source install/setup.bash)") from exc
    if not os.access(path, os.X_OK):
        raise GraphError(f"{path} is not an executable")
    return path


def namespaced_params_file(path, namespace, directory):
    """A copy of a rig parameter file whose sections name the nodes under the rig's namespace.

    rcl matches a section `rotary_table` to the node /rotary_table only, not to /<rig>/rotary_table.
    """
    import yaml
    data = yaml.safe_load(pathlib.Path(path).read_text()) or {}
    renamed = {(name if name.startswith("/") else f"{namespace}/{name}"): section for name, section in data.items()}
    target = pathlib.Path(directory) / f"params{namespace.replace('/', '_')}.yaml"
    target.write_text(yaml.safe_dump(renamed, sort_keys=False))
    return target


def _ros_value(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


class Graph:
    """Node processes of one rig; each gets the rig's parameter file and its own overrides.

    The nodes are forked from a fork server (autocal.forkserver, docs/contracts.md) that has their modules
    imported: the one the autocal executable started as the command began, else one started here with the
    graph's first node. A package the server does not know is started from its executable.
    No node outlives the command: a parent-death signal (SIGTERM) ties the server to the command and each node
    to the server (autocal_core.supervision), so a `kill -9` of autocal still ends every node it started
    (within about a second) and stops the table.
    Create the graph and start nodes from the thread that lives as long as the graph (the main thread): the
    kernel sends the signal when the starting thread ends.
    """

    def __init__(self, params_file, log_dir, env, namespace="/"):
        self.log_dir = pathlib.Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = env
        self.namespace = namespace
        self.params_file = pathlib.Path(params_file)
        if namespace != "/":
            self.params_file = namespaced_params_file(self.params_file, namespace, self.log_dir.parent)
        self.processes = {}
        self._interrupted = set()
        self.server = forkserver.take()

    def start(self, package, overrides=None):
        command = [str(node_executable(package)), "--ros-args", "--params-file", str(self.params_file)]
        if self.namespace != "/":
            command += ["-r", f"__ns:={self.namespace}"]
        for name, value in (overrides or {}).items():
            command += ["-p", f"{name}:={_ros_value(value)}"]
        log_path = self.log_dir / f"{package}.log"
        env = dds.environment_for(package, self.env)
        if package in forkserver.TARGETS:
            try:
                if self.server is None:
                    self.server = forkserver.ForkServer(preload=forkserver.preload_for(package), env=self.env)
                self.processes[package] = (self.server.spawn(package, command, env, log_path), None)
            except (OSError, forkserver.ForkServerError) as exc:
                raise GraphError(f"cannot start {package}: {exc}") from exc
            return self.processes[package][0]
        log = open(log_path, "wb")
        try:
            # The node ties itself to this process (autocal_core.supervision) as its executable starts.
            env = dict(env, **{supervision.PARENT_ENV: str(os.getpid())})
            self.processes[package] = (subprocess.Popen(
                command, env=env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                start_new_session=True), log)
        except OSError as exc:
            log.close()
            raise GraphError(f"cannot start {package}: {exc}") from exc
        return self.processes[package][0]

    def dead(self):
        """Packages whose process has ended, with their exit codes."""
        return {name: proc.returncode for name, (proc, _) in self.processes.items() if proc.poll() is not None}

    def log_tail(self, package, lines=15):
        path = self.log_dir / f"{package}.log"
        if not path.exists():
            return ""
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])

    def interrupt(self):
        """SIGINT to every node (their own shutdown stops the table), newest first, without waiting for them:
        they shut down while the command goes on; stop() then waits. Once only: a second SIGINT would
        interrupt a node's own shutdown."""
        for name in reversed(list(self.processes)):
            proc, _ = self.processes[name]
            if proc.poll() is None and name not in self._interrupted:
                proc.send_signal(signal.SIGINT)
                self._interrupted.add(name)

    def stop(self, timeout=10.0):
        """SIGINT to every node not interrupted yet, then waits for every one; SIGKILL stragglers."""
        self.interrupt()
        deadline = time.monotonic() + timeout
        for name in reversed(list(self.processes)):
            proc, log = self.processes[name]
            try:
                proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)
            if log is not None:
                log.close()
        self.processes.clear()
        self._interrupted.clear()
        if self.server is not None:
            self.server.close()
            self.server = None

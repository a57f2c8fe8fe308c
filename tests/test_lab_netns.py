"""Across machines: the rig's graph in one network namespace, the calibration command in another.

Two Linux network namespaces joined by a veth pair stand for two machines of a lab; both run with the
lab profile (`autocal lab-profile`: unicast discovery of the other's address on the veth, no multicast).
The namespaces, the pair and their addresses are this test's own and are removed at the end. Root only.
"""

import os
import re
import subprocess

import pytest

from rostest_support import ROOT, executable, ros_environment, run_directory, wait_for

SHORT = ROOT / "src" / "calib_sequencer" / "procedures" / "short.yaml"

pytestmark = pytest.mark.skipif(os.geteuid() != 0, reason="network namespaces need root (ip netns)")


def _ip(*args):
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True, timeout=30)


class Machines:
    """Two namespaces a and b joined by a veth pair, 10.231.<k>.1 and .2/24 (addresses inside them only)."""

    def __init__(self):
        tag = os.getpid() % 100000
        self.names = {"a": f"autocal_lab_a{tag}", "b": f"autocal_lab_b{tag}"}
        self.links = {"a": f"acla{tag}", "b": f"aclb{tag}"}
        subnet = 10 + tag % 200
        self.address = {"a": f"10.231.{subnet}.1", "b": f"10.231.{subnet}.2"}
        self.made = []
        for side in "ab":
            _ip("netns", "add", self.names[side])
            self.made.append(self.names[side])
        _ip("link", "add", self.links["a"], "type", "veth", "peer", "name", self.links["b"])
        for side in "ab":
            ns, link = self.names[side], self.links[side]
            _ip("link", "set", link, "netns", ns)
            _ip("-n", ns, "addr", "add", f"{self.address[side]}/24", "dev", link)
            _ip("-n", ns, "link", "set", link, "up")
            _ip("-n", ns, "link", "set", "lo", "up")

    def command(self, side, *args):
        return ["ip", "netns", "exec", self.names[side], *map(str, args)]

    def sockets(self, side):
        """Local addresses of every UDP and TCP socket in the namespace."""
        out = subprocess.run(self.command(side, "ss", "-Htuan"), capture_output=True, text=True, timeout=30,
                             check=True).stdout
        return {re.sub(r":[^:]*$", "", line.split()[4]) for line in out.splitlines() if line.strip()}

    def remove(self):
        for ns in reversed(self.made):  # the veth pair goes with its namespaces
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=30)


@pytest.fixture
def machines():
    made = Machines()
    try:
        yield made
    finally:
        made.remove()


def _process(machines, side, log, *args, env):
    return subprocess.Popen(machines.command(side, executable("autocal"), *args), env=env, stdout=log,
                            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)


def _end(proc):
    if proc.poll() is None:
        proc.send_signal(2)  # SIGINT: autocal stops the table and its graph
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)


def test_a_calibration_runs_across_two_namespaces_over_unicast_on_the_veth_only(machines, tmp_path):
    env = {}
    for side, other in (("a", "b"), ("b", "a")):
        profile = tmp_path / f"lab_{side}.xml"
        subprocess.run(machines.command(side, executable("autocal"), "lab-profile", "--interface",
                                        machines.links[side], "--peer", machines.address[other], "--out", profile),
                       env=ros_environment(), check=True, capture_output=True, timeout=60)
        env[side] = dict(ros_environment(), AUTOCAL_DDS_PROFILE=str(profile), FASTRTPS_DEFAULT_PROFILES_FILE=str(profile),
                         FASTDDS_DEFAULT_PROFILES_FILE=str(profile))
    rig_log, cal_log = open(tmp_path / "rig.log", "w+"), open(tmp_path / "calibrate.log", "w+")
    rig = _process(machines, "a", rig_log, "up", "--sim", env=env["a"])
    calibrate = None
    try:
        wait_for(lambda: "graph running" in (tmp_path / "rig.log").read_text(), 120, message="the rig's graph")
        calibrate = _process(machines, "b", cal_log, "calibrate", "--attach", "--procedure", SHORT,
                             "--out", tmp_path / "runs", "--unit", "lab_unit", env=env["b"])
        # While the run goes: every socket of both machines is on its veth address, none on any other.
        wait_for(lambda: "step 2/" in (tmp_path / "calibrate.log").read_text(), 300, message="the run's second step",
                 interval=0.2)
        for side in "ab":
            bound = machines.sockets(side)
            assert bound and bound <= {machines.address[side]}, (side, bound)
        assert calibrate.wait(600) == 0, (tmp_path / "calibrate.log").read_text()
    finally:
        if calibrate is not None:
            _end(calibrate)
        _end(rig)
        rig_log.close()
        cal_log.close()
    text = (tmp_path / "calibrate.log").read_text()
    run = run_directory(text)
    assert (run / "calibration.yaml").is_file() and (run / "bag" / "bag_0.mcap").is_file()
    assert f"calibration: {run / 'calibration.yaml'}" in text, text

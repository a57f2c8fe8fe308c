"""Benchmark of the operator console in Debian's chromium (Playwright): STOP click -> AB on the wire during
rotations, and the console node at 1,000 frames/s with two pages open (bridge losses, node CPU, plot rate).

Run: source tools/env.sh && python bench/operator_console.py [--clicks 50] [--seconds 30]
"""

import argparse
import os
import pathlib
import statistics
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from rostest_support import NodeProcess, ros_environment, wait_for  # noqa: E402

CHROMIUM = "/usr/bin/chromium"


def percentile(values, q):
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, round(q / 100 * (len(ordered) - 1))))]


def cpu_seconds(pid):
    """utime + stime of a process (all its threads), in seconds."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def open_page(browser, url):
    context = browser.new_context(viewport={"width": 1400, "height": 1300})
    page = context.new_page()
    page.goto(url)
    page.wait_for_function("window.consoleStats && window.consoleStats.updates > 2", timeout=30000)
    return context, page


def stop_latency(browser, clicks, work):
    """STOP clicked in the page while the table turns: from the click to AB on the emulator's wire."""
    from test_operator_console_browser import ConsoleRig, request
    rig = ConsoleRig(work / "stop")
    context = None
    try:
        client = {"X-Console-Client": "bench"}
        assert request(rig.url + "api/table/home", "POST", {}, client)[0] == 200
        wait_for(lambda: (s := rig.state())["table"]["homed"] and not s["table"]["moving"], 90, message="homed")
        request(rig.url + "api/control", "DELETE", {}, client)
        context, page = open_page(browser, rig.url)
        stop = page.get_by_role("button", name="STOP")
        to_ab, to_ab_driver, to_page = [], [], []
        for i in range(clicks):
            page.fill("#rotate-ia", "20" if i % 2 else "-20")
            page.fill("#rotate-oa", "0")
            page.fill("#rotate-time", "0")
            page.click("#rotate")
            wait_for(lambda: (s := rig.state())["table"]["inner"]["moving"] and abs(s["table"]["inner"]["rate"]) > 19,
                     20, message="turning at 20 deg/s")
            t0 = time.monotonic()
            stop.click()
            ab = wait_for(lambda: rig.ab_since(t0), 5, interval=0.0005, message="AB on the wire")
            # The click as the page saw it (its event's time, epoch ms) against AB's time on the wire.
            clicked = page.evaluate("window.consoleStats.lastStop") / 1000.0
            to_ab.append(ab + (time.time() - time.monotonic()) - clicked)
            to_ab_driver.append(ab - t0)
            page.wait_for_function("document.getElementById('manual-message').textContent.startsWith('STOP')")
            to_page.append(time.monotonic() - t0)
            page.evaluate("document.getElementById('manual-message').textContent = ''")
            wait_for(lambda: not rig.state()["table"]["moving"], 10, message="standing")
        return to_ab, to_ab_driver, to_page
    finally:
        if context is not None:
            context.close()
        rig.close()


class BridgeCounters:
    """imu_bridge's /diagnostics counters, heard by a node of this process (the baseline has no console)."""

    def __init__(self):
        import threading

        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("bench_listener", context=self.context)
        self.values = {}
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on, 10)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _on(self, msg):
        for status in msg.status:
            if status.name.startswith("imu_bridge"):
                self.values = {kv.key: kv.value for kv in status.values}

    def close(self):
        import rclpy
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def throughput(browser, seconds, work, with_console=True):
    """Console node at 1,000 frames/s (rig_sim at 2 kHz internal, decimation 2) with two pages open; without
    the console (with_console False), the bridge alone on the same machine at the same time, for comparison."""
    from test_operator_console_browser import LAYOUT, request
    work.mkdir(parents=True, exist_ok=True)
    params = work / "rig_sim.yaml"
    params.write_text("rig_sim:\n  ros__parameters:\n"
                      f"    table_link: {work / 'table'}\n    imu_link: {work / 'imu'}\n"
                      f"    truth_file: {work / 'truth.yaml'}\n    internal_rate_hz: 2000.0\n    decimation: 2\n"
                      "    seed: 1\n")
    env = ros_environment()
    nodes = []
    contexts = []
    try:
        nodes.append(NodeProcess("rig_sim", ["--ros-args", "--params-file", params], env=env, log_dir=work))
        wait_for(lambda: (work / "table").exists() and (work / "imu").exists(), 60, message="rig_sim links",
                 processes=nodes)
        nodes.append(NodeProcess("imu_bridge", ["--ros-args", "-p", f"port:={work / 'imu'}",
                                                "-p", f"layout_file:={LAYOUT}"], env=env, log_dir=work))
        nodes.append(NodeProcess("rotary_table", ["--ros-args", "-p", f"port:={work / 'table'}"], env=env,
                                 log_dir=work))
        if not with_console:
            return bridge_alone(seconds, nodes)
        console = NodeProcess("operator_console", ["--ros-args", "-p", "http_port:=0", "-p", f"layout_file:={LAYOUT}",
                                                   "-p", f"output_root:={work / 'runs'}",
                                                   "-p", f"url_file:={work / 'url'}"], env=env, log_dir=work)
        nodes.append(console)
        wait_for((work / "url").exists, 30, message="the console's URL", processes=nodes)
        url = (work / "url").read_text().split()[0]

        def state():
            return request(url + "api/state")[1]
        wait_for(lambda: (s := state())["table"] and s["table"]["connected"] and s["limits"]
                 and s["link"]["bridge"].get("frames"), 60, message="table, limits and bridge", processes=nodes)
        client = {"X-Console-Client": "bench"}
        assert request(url + "api/table/home", "POST", {}, client)[0] == 200
        wait_for(lambda: (s := state())["table"]["homed"] and not s["table"]["moving"], 90, message="homed")
        assert request(url + "api/table/rotate", "POST", {"rate_ia": 20, "rate_oa": 0, "time": 0}, client)[0] == 200
        request(url + "api/control", "DELETE", {}, client)
        pages = [open_page(browser, url) for _ in range(2)]
        contexts = [c for c, _ in pages]
        time.sleep(3.0)  # warm-up: a benchmark measures over a period, nothing is synchronised on it
        groups = pages[0][1].locator("#plots .plot").count()
        s0, cpu0, t0 = state(), cpu_seconds(console.pid), time.monotonic()
        plots0 = [p.evaluate("window.consoleStats.plotUpdates") for _, p in pages]
        time.sleep(seconds)
        s1, cpu1, t1 = state(), cpu_seconds(console.pid), time.monotonic()
        plots1 = [p.evaluate("window.consoleStats.plotUpdates") for _, p in pages]
        request(url + "api/stop", "POST", {})
        elapsed = t1 - t0
        b0, b1 = s0["link"]["bridge"], s1["link"]["bridge"]
        return {"elapsed": elapsed, "cpu": 100 * (cpu1 - cpu0) / elapsed,
                "bridge_rate": float(b1["frame_rate_hz"]),
                "bridge_lost": int(b1["lost_frames"]) - int(b0["lost_frames"]),
                "bridge_rejected": int(b1["rejected_frames"]) - int(b0["rejected_frames"]),
                "console_rate": (s1["link"]["frames"] - s0["link"]["frames"]) / elapsed,
                "plot_rates": [(b - a) / groups / elapsed for a, b in zip(plots0, plots1)], "groups": groups}
    finally:
        for context in contexts:
            context.close()
        for node in reversed(nodes):
            node.close()


def bridge_alone(seconds, nodes):
    listener = BridgeCounters()
    try:
        wait_for(lambda: listener.values.get("frames"), 60, message="imu_bridge's diagnostics", processes=nodes)
        time.sleep(3.0)  # warm-up, as with the console
        b0, t0 = dict(listener.values), time.monotonic()
        time.sleep(seconds)
        b1, t1 = dict(listener.values), time.monotonic()
        return {"elapsed": t1 - t0, "bridge_rate": float(b1["frame_rate_hz"]),
                "bridge_lost": int(b1["lost_frames"]) - int(b0["lost_frames"]),
                "bridge_rejected": int(b1["rejected_frames"]) - int(b0["rejected_frames"])}
    finally:
        listener.close()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clicks", type=int, default=50, help="STOP clicks during rotations")
    parser.add_argument("--seconds", type=float, default=30.0, help="measuring window at 1,000 frames/s")
    parser.add_argument("--only", choices=("stop", "rate"), help="one of the two measurements")
    args = parser.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 100 + 1))
    os.environ.update({k: v for k, v in ros_environment().items() if k.startswith(("RMW_", "FAST", "ROS_"))})
    from playwright.sync_api import sync_playwright
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at start; chromium headless")
    with tempfile.TemporaryDirectory(prefix="console_bench_") as work, sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        try:
            if args.only != "rate":
                stop_figures(browser, args.clicks, pathlib.Path(work))
            if args.only != "stop":
                rate_figures(browser, args.seconds, pathlib.Path(work))
        finally:
            browser.close()


def stop_figures(browser, clicks, work):
    """Prints the STOP latencies."""
    to_ab, to_ab_driver, to_page = stop_latency(browser, clicks, work)
    driver = [v * 1000 for v in to_ab_driver]
    print(f"Playwright's click call -> AB on the wire: p50 {percentile(driver, 50):.1f} ms  "
          f"p99 {percentile(driver, 99):.1f} ms (includes the driver's own round trips)")
    ms = [v * 1000 for v in to_ab]
    print(f"STOP click event in the page -> AB on the wire, during rotations: n={len(ms)}  p50 {percentile(ms, 50):.1f} ms  "
          f"p90 {percentile(ms, 90):.1f} ms  p99 {percentile(ms, 99):.1f} ms  max {max(ms):.1f} ms  "
          f"mean {statistics.mean(ms):.1f} ms ({'meets' if percentile(ms, 99) < 100 else 'MISSES'} "
          f"the 100 ms target)")
    page_ms = [v * 1000 for v in to_page]
    print(f"STOP click -> the page shows the answer: p50 {percentile(page_ms, 50):.1f} ms  "
          f"p99 {percentile(page_ms, 99):.1f} ms")


def rate_figures(browser, seconds, work):
    """Prints the bridge alone, then the console with two pages, at 1,000 frames/s."""
    base = throughput(browser, seconds, work / "baseline", with_console=False)
    print(f"baseline, no console, table at rest, {base['elapsed']:.0f} s: bridge {base['bridge_rate']:.0f} frames/s, lost "
          f"{base['bridge_lost']}, rejected {base['bridge_rejected']}")
    r = throughput(browser, seconds, work / "rate")
    print(f"1,000 frames/s, two pages, {r['elapsed']:.0f} s, table turning: bridge {r['bridge_rate']:.0f} "
          f"frames/s, lost {r['bridge_lost']}, rejected {r['bridge_rejected']}; console received "
          f"{r['console_rate']:.0f} frames/s; console node CPU {r['cpu']:.1f}% of one core "
          f"({'meets' if r['cpu'] <= 25 else 'MISSES'} 25 %); plots redrawn "
          + ", ".join(f"{v:.1f}/s" for v in r["plot_rates"]) + f" ({r['groups']} plots per page)")


if __name__ == "__main__":
    main()

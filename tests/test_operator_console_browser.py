"""The operator console in a real browser (Debian's chromium, headless, driven by Playwright) against the simulated rig.

The rig: both emulators in this process on real pseudo-terminals (so the test sees the ESP301's wire), the
rig's nodes and operator_console as processes; every one of them, the browser and the ptys end with the module.
"""

import json
import pathlib
import re
import shutil
import time
import urllib.error
import urllib.request

import pytest
from ament_index_python.packages import get_package_share_directory

from rostest_support import NodeProcess, ros_environment, wait_for

CHROMIUM = "/usr/bin/chromium"
LAYOUT = pathlib.Path(get_package_share_directory("autocal_core"), "layouts", "scc4.yaml")
# Motion commands of the ESP301 (a move, a home search, a rotation's start): none may follow a refused move.
MOTION = re.compile(r"^\d*(PA|PR|MV|OR)")

# Screenshots of the page go here too (build/ is the workspace's output, kept after the run; pytest's
# temporary directories are pruned): look at them.
SHOTS = pathlib.Path(__file__).resolve().parents[1] / "build" / "test-output" / "operator_console"


def request(url, method="GET", body=None, headers=None):
    """(status, JSON answer) of one call of the console's API."""
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url, data=data, method=method, headers={
        **({"Content-Type": "application/json"} if body is not None else {}), **(headers or {})})
    try:
        with urllib.request.urlopen(req, timeout=10) as response:
            return response.status, json.loads(response.read() or b"null")
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read() or b"null")


def start_console(node_processes, tmp_path):
    """(process, page URL) of an operator_console node on its own (port 0, runs under tmp_path), its URL waited for."""
    url_file = tmp_path / "console-url"
    console = node_processes("operator_console", ["--ros-args", "-p", "http_port:=0", "-p",
                                                  f"output_root:={tmp_path / 'runs'}", "-p",
                                                  f"layout_file:={LAYOUT}", "-p", f"url_file:={url_file}"])
    wait_for(url_file.exists, 30, message="the console's URL", processes=[console])
    return console, url_file.read_text().split()[0]


class ConsoleRig:
    """The simulated rig, its nodes and the console node; `url` is the page."""

    def __init__(self, tmp, console_args=()):
        from rig_sim.rig import RigOptions, SimulatedRig
        self.tmp = tmp
        self.runs = tmp / "runs"
        self.sim = SimulatedRig(RigOptions(table_link=tmp / "table", imu_link=tmp / "imu",
                                           truth_file=tmp / "truth.yaml", seed=5))
        self.sim.start()
        self.processes = []
        try:
            start = self.start
            start("imu_bridge", "-p", f"port:={tmp / 'imu'}", "-p", f"layout_file:={LAYOUT}")
            start("rotary_table", "-p", f"port:={tmp / 'table'}")
            start("calib_solver")
            start("calib_sequencer", "-p", f"output_root:={self.runs}", "-p", f"layout_file:={LAYOUT}")
            self.url = self.start_console(tmp / "console-url", *console_args)
            wait_for(lambda: (s := self.state()) and s["table"] and s["table"]["connected"] and s["limits"]
                     and s["link"]["frames"] > 10, 60, message="a connected table, its limits and frames",
                     processes=self.processes)
        except BaseException:
            self.close()
            raise

    def start(self, package, *params):
        process = NodeProcess(package, ["--ros-args", *params], log_dir=self.tmp)
        self.processes.append(process)
        return process

    def start_console(self, url_file, *params):
        self.console = self.start("operator_console", "-p", "http_port:=0", "-p", f"output_root:={self.runs}",
                                  "-p", f"layout_file:={LAYOUT}", "-p", f"url_file:={url_file}", *params)
        wait_for(url_file.exists, 30, message="the console's URL", processes=[self.console])
        return url_file.read_text().split()[0]

    def state(self):
        status, answer = request(self.url + "api/state")
        return answer if status == 200 else None

    def commands_since(self, t0):
        return [c for t, c in self.sim.table.commands if t >= t0]

    def ab_since(self, t0):
        return next((t for t, c in self.sim.table.commands if c == "AB" and t >= t0), None)

    def close(self):
        for process in reversed(self.processes):
            process.close()
        self.sim.stop()
        # The nodes' logs beside the screenshots: pytest's temporary directories are pruned.
        logs = SHOTS / "logs"
        logs.mkdir(parents=True, exist_ok=True)
        for log in self.tmp.glob("*.log"):
            shutil.copy2(log, logs / log.name)


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    made = ConsoleRig(tmp_path_factory.mktemp("console"))
    try:
        status, answer = request(made.url + "api/table/home", "POST", {}, {"X-Console-Client": "fixture"})
        assert status == 200, answer
        wait_for(lambda: (s := made.state()) and s["table"]["homed"] and not s["table"]["moving"], 90,
                 message="the table homed", processes=made.processes)
        request(made.url + "api/control", "DELETE", {}, {"X-Console-Client": "fixture"})
        yield made
    finally:
        made.close()


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright
    with sync_playwright() as p:
        launched = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        try:
            yield launched
        finally:
            launched.close()


def screenshot(page, name, rig):
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.page.screenshot(path=str(rig.tmp / name), full_page=True)
    shutil.copy2(rig.tmp / name, SHOTS / name)


class Page:
    """A page of the console in its own browser context (its own client cookie), with what it requested and logged."""

    def __init__(self, browser, url):
        self.url = url
        self.context = browser.new_context(viewport={"width": 1400, "height": 1300})
        self.foreign = []      # requests for anything but the console (refused)
        self.errors = []       # console errors and uncaught exceptions

        def refuse(r):
            self.foreign.append(r.request.url)
            r.abort()
        # Only what is not the console's is routed (to Python, and refused): a routed request waits for this
        # process to call Playwright, which would hold the console's own requests (a STOP) in a test's wait loop.
        self.context.route(re.compile("^(?!" + re.escape(url) + ")(?!data:)"), refuse)
        self.page = self.context.new_page()
        self.page.on("console", lambda m: m.type == "error" and self.errors.append(m.text))
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.goto(url)
        self.page.wait_for_function("window.consoleStats && window.consoleStats.updates > 2", timeout=20000)

    def text(self, selector):
        return self.page.locator(selector).inner_text()

    def wait_text(self, selector, pattern, timeout=20.0):
        """Waits until the element's text matches the regular expression."""
        try:
            return wait_for(lambda: re.search(pattern, self.text(selector)), timeout)
        except TimeoutError:
            raise TimeoutError(f"{selector} did not match {pattern!r} within {timeout} s: "
                               f"{self.text(selector)!r}") from None

    def close(self):
        try:  # release control for the next page
            self.page.evaluate("fetch('/api/control', {method: 'DELETE', headers: {'Content-Type': "
                               "'application/json'}, body: '{}'})")
        finally:
            self.context.close()


@pytest.fixture
def pages(browser, rig):
    opened = []

    def open_page():
        page = Page(browser, rig.url)
        opened.append(page)
        return page
    yield open_page
    for page in opened:
        page.close()


def refused_fetch(text):
    """Chromium logs every 4xx answer of a fetch as a console error: the only errors a refusal may cause."""
    return re.match(r"Failed to load resource: the server responded with a status of 4\d\d", text)


def test_the_page_loads_everything_from_the_console_and_its_plots_update_at_10_per_second(pages, rig):
    page = pages()
    assert page.foreign == []
    assert page.errors == []
    stats = page.page.evaluate("window.consoleStats")
    assert stats["lastUpdate"]["fields"]["shown"], "no field marked show reached the page"
    groups = page.page.locator("#plots .plot").count()
    assert groups >= 2
    # Plots redrawn: count the redraws of one plot (each push redraws every plot) over 2 s.
    before = page.page.evaluate("window.consoleStats.plotUpdates")
    t0 = time.monotonic()
    page.page.wait_for_timeout(2000)
    redraws = (page.page.evaluate("window.consoleStats.plotUpdates") - before) / groups
    assert redraws / (time.monotonic() - t0) >= 10, redraws
    assert page.text("#connected") == "yes" and page.text("#homed") == "yes"
    assert float(page.text("#frame-rate")) > 40
    assert "rotary_table" in page.text("#diagnostics") and "imu_bridge" in page.text("#diagnostics")
    assert page.page.get_by_role("button", name="STOP").is_visible()
    screenshot(page, "console-idle.png", rig)
    assert page.foreign == [] and page.errors == []


def _rotate_from_page(page, rig):
    page.page.fill("#rotate-ia", "20")
    page.page.fill("#rotate-oa", "0")
    page.page.fill("#rotate-time", "0")
    page.page.click("#rotate")
    page.wait_text("#manual-message", "sent: rotate")
    try:
        wait_for(lambda: (s := rig.state())["table"]["inner"]["moving"] and abs(s["table"]["inner"]["rate"]) > 19,
                 20)
    except TimeoutError:
        state = rig.state()
        raise TimeoutError(f"the table is not turning at 20 deg/s: {state['table']}, last goal {state['last_goal']}")


@pytest.mark.parametrize("how", ["button", "escape"])
def test_stop_during_a_rotation_sends_ab_and_the_page_shows_the_table_standing(pages, rig, how):
    page = pages()
    _rotate_from_page(page, rig)
    page.wait_text("#ia-moving", "^yes$")
    t0 = time.monotonic()
    if how == "button":
        page.page.get_by_role("button", name="STOP").click()
    else:
        page.page.keyboard.press("Escape")
    try:
        ab = wait_for(lambda: rig.ab_since(t0), 5, interval=0.001)
    except TimeoutError:
        raise TimeoutError(f"no AB on the ESP301's wire within 5 s of STOP ({how}); the page says "
                           f"{page.text('#manual-message')!r}; wire since t0-1 s: "
                           f"{[(round(t - t0, 3), c) for t, c in rig.sim.table.commands if t >= t0 - 1 and c[-1] != '?' and 'T' not in c]}; "
                           f"stats {page.page.evaluate('window.consoleStats.lastStop')}") from None
    assert ab - t0 < 1.0
    page.wait_text("#manual-message", "STOP: AB sent")
    page.wait_text("#ia-moving", "^no$")
    page.wait_text("#moving", "^no$")
    wait_for(lambda: abs(float(page.text("#ia-rate"))) < 0.01, 10, message="the page showing IA at rest")
    assert page.foreign == [] and page.errors == []


@pytest.mark.parametrize("field, value, limit", [("#move-ia", "500", "inner_min/inner_max"),
                                                  ("#move-oa", "-200", "outer_min/outer_max"),
                                                  ("#move-speed", "90", "max_speed")])
def test_a_move_beyond_a_limit_is_refused_naming_the_limit_and_nothing_is_sent(pages, rig, field, value, limit):
    page = pages()
    for name, default in (("#move-ia", "10"), ("#move-oa", "10"), ("#move-speed", "0")):
        page.page.fill(name, default)
    page.page.fill(field, value)
    t0 = time.monotonic()
    page.page.click("#move")
    page.wait_text("#manual-message", re.escape(limit))
    assert "refused" in page.text("#manual-message")
    # Long enough for a goal to have reached the wire had one been sent (the table polls at 10 Hz).
    page.page.wait_for_timeout(500)
    assert [c for c in rig.commands_since(t0) if MOTION.match(c)] == []
    assert rig.state()["table"]["active_goal"] == ""
    assert all(refused_fetch(e) for e in page.errors), page.errors


def test_a_rotation_beyond_the_cable_wrap_is_refused_naming_it(pages, rig):
    page = pages()
    page.page.fill("#rotate-ia", "0")
    page.page.fill("#rotate-oa", "30")
    page.page.fill("#rotate-time", "60")
    t0 = time.monotonic()
    page.page.click("#rotate")
    page.wait_text("#manual-message", "cable_wrap")
    page.page.wait_for_timeout(500)
    assert [c for c in rig.commands_since(t0) if MOTION.match(c) or c.endswith("MV+") or c.endswith("MV-")] == []


def test_a_second_page_cannot_start_a_run_while_the_first_holds_control_but_can_stop(pages, rig):
    first, second = pages(), pages()
    first.page.click("#take-control")
    first.wait_text("#control-status", "you hold control")
    second.wait_text("#control-status", "another client holds control")
    second.page.select_option("#procedure", "shipped/short.yaml")
    second.page.click("#start-run")
    second.wait_text("#validation", "another client holds control")
    assert rig.state()["run"] is None or rig.state()["run"]["status"] != "running"
    second.page.click("#home")
    second.wait_text("#manual-message", "409")
    # The holder moves the table; the viewer stops it.
    _rotate_from_page(first, rig)
    t0 = time.monotonic()
    second.page.get_by_role("button", name="STOP").click()
    wait_for(lambda: rig.ab_since(t0), 5, interval=0.001, message="AB after the second page's STOP")
    wait_for(lambda: not rig.state()["table"]["moving"], 10, message="the table standing")


def test_a_short_procedure_run_from_the_page_ends_with_residuals_a_report_and_a_history_entry(pages, rig):
    page = pages()
    page.page.select_option("#procedure", "shipped/short.yaml")
    page.page.click("#validate")
    page.wait_text("#validation", r"valid: short, 9 steps, planned")
    page.page.click("#start-run")
    page.wait_text("#validation", "started: 9 steps")
    page.wait_text("#run-line", r"running - step [2-8] of 9 ", timeout=60)
    page.wait_text("#live-mean", r"\.(x|y|z)", timeout=60)
    screenshot(page, "console-during-run.png", rig)
    page.wait_text("#run-result", "run succeeded", timeout=180)
    page.wait_text("#residuals", "acc1")
    assert {"gyro_lo", "gyro_hi", "acc1", "acc2", "acc3", "acc4"} <= set(re.findall(r"\b(gyro_\w+|acc\d)\b",
                                                                                    page.text("#residuals")))
    assert "±" in page.text("#parameters")
    link = page.page.locator("#report-link")
    href = link.get_attribute("href")
    assert href.startswith("/runs/") and href.endswith("/report.html")
    run_name = href.split("/")[2]
    assert (rig.runs / run_name / "calibration.yaml").is_file()
    page.wait_text("#history", re.escape(run_name) + r"\s+short\s+succeeded")
    screenshot(page, "console-run-end.png", rig)
    with urllib.request.urlopen(rig.url.rstrip("/") + href, timeout=10) as response:
        assert response.status == 200 and b"<html" in response.read(2000).lower()
    status, history = request(rig.url + "api/runs")
    assert history["runs"][0]["name"] == run_name and history["runs"][0]["status"] == "succeeded"
    assert page.foreign == [] and page.errors == []


def test_a_foreign_origin_is_refused_for_state_changes_and_the_websocket(rig):
    import asyncio

    import aiohttp
    status, answer = request(rig.url + "api/stop", "POST", {}, {"Origin": "http://elsewhere.invalid"})
    assert status == 403 and answer["error"] == "foreign_origin"
    status, answer = request(rig.url + "api/table/move", "POST", {"ia": 1, "oa": 1},
                             {"Origin": "http://elsewhere.invalid"})
    assert status == 403

    async def ws(origin):
        async with aiohttp.ClientSession() as session:
            try:
                async with session.ws_connect(rig.url + "ws", origin=origin) as socket:
                    message = await socket.receive_json(timeout=5)
                    return message["type"]
            except aiohttp.WSServerHandshakeError as exc:
                return exc.status
    def in_thread(origin):  # Playwright's sync API keeps an event loop running in this thread
        import concurrent.futures
        with concurrent.futures.ThreadPoolExecutor(1) as pool:
            return pool.submit(asyncio.run, ws(origin)).result(30)
    assert in_thread("http://elsewhere.invalid") == 403
    assert in_thread(rig.url.rstrip("/")) == "update"
    # A form post (no JSON body) changes nothing either.
    req = urllib.request.Request(rig.url + "api/stop", data=b"x=1", method="POST")
    with pytest.raises(urllib.error.HTTPError) as refused:
        urllib.request.urlopen(req, timeout=10)
    assert refused.value.code == 415


def test_errors_are_json_with_a_4xx_status_never_a_trace(rig):
    for method, path, body, code in [("GET", "api/nothing", None, 404), ("POST", "api/table/move", {"ia": "x"}, 400),
                                     ("POST", "api/table/rotate", {"rate_ia": 1, "bogus": 2}, 400),
                                     ("POST", "api/procedures/validate", {"procedure": "shipped/none.yaml"}, 404),
                                     ("DELETE", "api/runs/current", {}, 404), ("GET", "runs/../etc/passwd", None, 404)]:
        status, answer = request(rig.url + path, method, body, {"X-Console-Client": "errors-test"})
        assert status == code, (path, answer)
        assert set(answer) >= {"error", "detail"} and "Traceback" not in answer["detail"], answer
    request(rig.url + "api/control", "DELETE", {}, {"X-Console-Client": "errors-test"})
    status, doc = 200, urllib.request.urlopen(rig.url + "api", timeout=10).read().decode()
    assert "POST /api/stop" in doc


def test_a_non_loopback_bind_needs_the_token(rig, tmp_path):
    token_file = tmp_path / "token"
    console = NodeProcess("operator_console", ["--ros-args", "-p", "bind:=0.0.0.0", "-p", "http_port:=0",
                                               "-p", f"output_root:={tmp_path}", "-p", f"token_file:={token_file}",
                                               "-p", f"url_file:={tmp_path / 'url'}"],
                          env=ros_environment(), log_dir=tmp_path)
    try:
        wait_for((tmp_path / "url").exists, 30, message="the console's URL", processes=[console])
        port = (tmp_path / "url").read_text().split()[0].rstrip("/").rsplit(":", 1)[1]
        base = f"http://127.0.0.1:{port}/"
        token = token_file.read_text().strip()
        assert oct(token_file.stat().st_mode & 0o777) == "0o600" and len(token) >= 20
        for path in ("api/state", "", "static/console.js"):
            status, answer = request(base + path) if path == "api/state" else (None, None)
            if path != "api/state":
                with pytest.raises(urllib.error.HTTPError) as refused:
                    urllib.request.urlopen(base + path, timeout=10)
                status = refused.value.code
            assert status == 401, path
        assert request(base + "api/stop", "POST", {})[0] == 401
        assert request(base + "api/state", headers={"Authorization": "Bearer wrong"})[0] == 401
        assert request(base + "api/state", headers={"Authorization": f"Bearer {token}"})[0] == 200
        # /login?token= sets the cookie a browser then sends.
        opener = urllib.request.build_opener(urllib.request.HTTPCookieProcessor())
        with opener.open(base + f"login?token={token}", timeout=10) as response:
            assert response.status == 200 and b"STOP" in response.read()
        with opener.open(base + "api/state", timeout=10) as response:
            assert response.status == 200
    finally:
        console.close()


def test_foxglove_serves_the_table_state_and_the_sensor_frames_to_a_client_of_its_protocol(rig, tmp_path):
    """A client of the Foxglove WebSocket protocol (JSON control messages, binary message data)."""
    import asyncio
    import concurrent.futures
    import struct

    import aiohttp
    console = NodeProcess("operator_console", ["--ros-args", "-p", "http_port:=0", "-p", "foxglove:=true",
                                               "-p", "foxglove_port:=0", "-p", f"output_root:={tmp_path}",
                                               "-p", f"url_file:={tmp_path / 'url'}"],
                          env=ros_environment(), log_dir=tmp_path)

    async def watch(url):
        """{topic: first message} of /table/state and /imu/raw_frame."""
        async with aiohttp.ClientSession() as session:
            async with session.ws_connect(url, protocols=("foxglove.sdk.v1",)) as socket:
                channels, got = {}, {}
                deadline = time.monotonic() + 30
                while len(got) < 2 and time.monotonic() < deadline:
                    msg = await socket.receive(timeout=10)
                    if msg.type == aiohttp.WSMsgType.TEXT:
                        data = json.loads(msg.data)
                        if data.get("op") == "advertise":
                            for channel in data["channels"]:
                                channels[channel["id"]] = channel["topic"]
                            await socket.send_str(json.dumps({"op": "subscribe", "subscriptions": [
                                {"id": cid, "channelId": cid} for cid in channels]}))
                    elif msg.type == aiohttp.WSMsgType.BINARY and msg.data[0] == 1:   # message data
                        subscription, = struct.unpack_from("<I", msg.data, 1)
                        got.setdefault(channels[subscription], json.loads(msg.data[13:]))
                    elif msg.type in (aiohttp.WSMsgType.CLOSED, aiohttp.WSMsgType.ERROR):
                        break
                return got
    try:
        wait_for(lambda: (tmp_path / "url").exists(), 30, message="the console's URLs", processes=[console])
        foxglove_url = (tmp_path / "url").read_text().split()[1]
        with concurrent.futures.ThreadPoolExecutor(1) as pool:   # Playwright's loop runs in this thread
            got = pool.submit(asyncio.run, watch(foxglove_url)).result(60)
        assert got["/table/state"]["connected"] is True and "outer_wrap" in got["/table/state"]
        assert "acc1.x" in got["/imu/raw_frame"]["values"] and got["/imu/raw_frame"]["sample_counter"] > 0
    finally:
        console.close()


def test_the_guard_against_foreign_requests_catches_one(pages):
    """The check of the page-load test can fail: a request for anything but the console is seen (and refused)."""
    page = pages()
    page.page.evaluate("fetch('http://elsewhere.invalid/chart.js').catch(() => null)")
    wait_for(lambda: page.page.evaluate("1") and page.foreign, 10, message="the foreign request seen")
    assert page.foreign == ["http://elsewhere.invalid/chart.js"]


def test_cancel_from_the_page_stops_the_table_first_then_ends_the_run(pages, rig):
    page = pages()
    page.page.select_option("#procedure", "shipped/short.yaml")
    page.page.click("#start-run")
    page.wait_text("#run-line", r"running - step [3-8] of 9 ", timeout=60)
    t0 = time.monotonic()
    page.page.click("#cancel-run")
    ab = wait_for(lambda: rig.ab_since(t0), 5, interval=0.001, message="AB after Cancel")
    page.wait_text("#validation", "table stopped, run canceling")
    page.wait_text("#run-result", r"run (canceled|aborted)", timeout=60)
    wait_for(lambda: not rig.state()["table"]["moving"], 10, message="the table standing")
    # Nothing moved the table after the AB but what the run's own end may send (no new motion).
    assert [c for t, c in rig.sim.table.commands if t > ab and MOTION.match(c)] == []
    run_name = rig.state()["run"]["run_directory"]
    status, history = request(rig.url + "api/runs")
    assert next(r for r in history["runs"] if r["name"] == run_name)["status"] in ("failed", "incomplete")


def test_the_page_lists_the_rigs_it_sees_shows_each_and_stops_the_one_shown(pages, rig, tmp_path):
    """A second simulated rig (/rig_b) beside the module's (the root namespace): the page lists both, shows
    each one's own table, and its STOP stops the rig shown only (no AB on the module's rig's wire)."""
    from rostest_support import Command
    other = Command("up", "--sim", "--rig", "rig_b", cwd=tmp_path)
    try:
        page = pages()
        options = "document.querySelectorAll('#rig option')"
        wait_for(lambda: page.page.evaluate(f"Array.from({options}, o => o.value).sort().join(',')") == ",rig_b",
                 120, interval=0.2, message=f"both rigs in the selector; autocal up: {other.text[-500:]}")
        assert page.text("#stop") == "STOP (root)" and page.text("#homed") == "yes"
        # What the page shows after each push (a MutationObserver's records come after the whole push's update).
        page.page.evaluate("""() => { window.shownPairs = new Set();
            const text = (id) => document.getElementById(id).textContent;
            new MutationObserver(() => window.shownPairs.add(JSON.stringify([text('stop'), text('homed')])))
              .observe(document.body, {subtree: true, childList: true, characterData: true}); }""")

        page.page.select_option("#rig", "rig_b")
        page.wait_text("#manual-message", r"showing rig rig_b")
        page.wait_text("#stop", r"^STOP rig_b$")
        page.wait_text("#homed", r"^no$")            # rig_b's own table: never homed
        wait_for(lambda: page.text("#frame-rate") not in ("-", "0"), 30, message="rig_b's frames on the page")
        t0 = time.monotonic()
        page.page.get_by_role("button", name="STOP").click()
        page.wait_text("#manual-message", r"STOP: AB sent.*\(rig rig_b\)")
        assert rig.ab_since(t0) is None, "the STOP of rig_b reached the module's rig"
        screenshot(page, "console-rig-b.png", rig)

        page.page.select_option("#rig", "")
        page.wait_text("#stop", r"^STOP \(root\)$")
        page.wait_text("#homed", r"^yes$")
        # Never a rig's name over another rig's table (rig_b's table is never homed, the root's is), and the
        # root shown again shows its table at once (the console kept it), not "-" until it publishes again.
        pairs = {tuple(json.loads(p)) for p in page.page.evaluate("Array.from(window.shownPairs)")}
        wrong = {("STOP rig_b", "yes"), ("STOP (root)", "no"), ("STOP (root)", "-")}
        assert not pairs & wrong, sorted(pairs)
        assert page.foreign == [] and page.errors == []
    finally:
        other.interrupt()

"""autocal console: the rig's graph (as `autocal up` starts it) plus the operator_console node, or the console alone."""

import pathlib
import sys
import tempfile
import time

from autocal import commands, rig
from autocal.graph import Graph, GraphError, dds_environment

URL_TIMEOUT = 30.0   # s for the console node to listen


def add_parser(sub):
    """The `console` subcommand's options (cli.py calls this)."""
    con = sub.add_parser("console", help="the operator console: the rig in a browser (live plots, STOP, runs)")
    where = con.add_mutually_exclusive_group()
    where.add_argument("--sim", action="store_true", help="start the simulated rig")
    where.add_argument("--imu-port", metavar="P", help="serial port of the sensor unit (real rig)")
    where.add_argument("--attach", action="store_true",
                       help="start only the console, for a graph already running in this ROS domain")
    con.add_argument("--table-port", metavar="P", help="serial port of the ESP301 (real rig)")
    con.add_argument("--layout", metavar="F", help="layout file of the sensor unit (default: the rig file's)")
    con.add_argument("--params", metavar="F", help="rig parameter file (default: the installed config/rig.yaml)")
    con.add_argument("--bind", metavar="ADDR", default="127.0.0.1",
                     help="address the page is served on (default 127.0.0.1; any other needs the token)")
    con.add_argument("--http-port", metavar="N", type=int, default=8080, help="port of the page (default 8080, 0: any)")
    con.add_argument("--out", metavar="DIR", help="root of the run directories (default: the rig file's, ./runs)")
    con.add_argument("--token-file", metavar="F", help="where the token of a non-loopback bind is kept "
                                                       "(default: <out>/console-token)")
    con.add_argument("--foxglove", action="store_true",
                     help="also serve the table state and the sensor frames to Foxglove on ws://127.0.0.1:8765")
    con.add_argument("--unit", metavar="NAME", help="name of the unit under calibration (default: sim or unit)")
    rig.add_rig_option(con)


def _wait_url(graph, url_file, alive):
    deadline = time.monotonic() + URL_TIMEOUT
    while not url_file.exists():
        alive()
        if time.monotonic() > deadline:
            raise commands.UserError(f"the console did not start within {URL_TIMEOUT:g} s; its log: "
                                     f"{graph.log_dir / 'operator_console.log'}")
        time.sleep(0.05)
    return url_file.read_text().split()    # the page's URL, then the Foxglove server's (--foxglove)


def run(args):
    from operator_console.access import is_loopback, make_token
    if not 0 <= args.http_port <= 65535:
        raise commands.UserError(f"--http-port {args.http_port}: allowed 0..65535 (0: any free port)")
    params_file, params = commands._params(args)
    out = pathlib.Path(args.out or params.get("calib_sequencer", {}).get("output_root") or "runs").resolve()
    work = pathlib.Path(tempfile.mkdtemp(prefix="autocal-console-"))
    url_file = work / "console-url"
    overrides = {"bind": args.bind, "http_port": args.http_port, "output_root": str(out), "url_file": str(url_file),
                 "unit_name": args.unit or ("sim" if args.sim else "unit"), "foxglove": bool(args.foxglove)}
    token = None
    if not is_loopback(args.bind):
        token_file = pathlib.Path(args.token_file) if args.token_file else out / "console-token"
        token = make_token(token_file)
        overrides["token_file"] = str(token_file.resolve())
    if args.attach:
        if args.layout:
            overrides["layout_file"] = str(commands._layout_path(args, params))
        env = dds_environment()
        graph = Graph(params_file, work / "logs", env, commands._namespace(args))
        rig_ = None

        def alive():
            dead = graph.dead()
            if dead:
                raise commands.UserError(f"the console node ended (exit {dead['operator_console']}):\n"
                                         f"{graph.log_tail('operator_console', 6)}")
    else:
        layout = commands._layout_path(args, params)
        if args.sim:
            commands._check_error_model(params, layout)
        overrides["layout_file"] = str(layout)
        rig_ = commands._Rig(args, params_file, params, layout, work)
        graph, env, alive = rig_.graph, rig_.env, rig_.alive
    try:
        if rig_ is not None:
            rig_.start()
        try:
            graph.start("operator_console", overrides)
        except GraphError as exc:
            raise commands.UserError(str(exc)) from None
        url, *foxglove = _wait_url(graph, url_file, alive)
        print(f"autocal: operator console at {url} (ROS_DOMAIN_ID {env['ROS_DOMAIN_ID']}, node logs in "
              f"{graph.log_dir}); Ctrl-C stops the table and the graph", flush=True)
        if foxglove:
            print(f"autocal: Foxglove server at {foxglove[0]} (table state, sensor frames)", flush=True)
        if token is not None:
            print(f"autocal: console token (once; also in {overrides['token_file']}): {token}", flush=True)
            print(f"autocal: open {url}login?token={token}", flush=True)
        while True:
            alive()
            time.sleep(0.5)
    finally:
        if rig_ is not None:
            rig_.stop()
        else:
            graph.stop()
        print(f"autocal: node logs in {graph.log_dir}", file=sys.stderr)

"""Where one `autocal calibrate` spends its start-up and its exit: seconds since this script started, at each phase.

Runs the command in this process with its phases wrapped by time marks (plan check, store, node start, the
ROS client, the ports, the hardware check, the goal, the result, the report, the client's close, each node's
exit, the certificate, the store), printed to stderr as `TL <s> cpu <s> <phase>` (the command's own CPU); the command's own output follows.
The nodes' first log lines (the run directory's logs/) give their side.

    source tools/env.sh && python bench/autocal_timeline.py calibrate --sim --procedure F [--out DIR] [...]
"""

import os
import sys
import threading
import time

START = time.time()


def mark(text):
    """Wall seconds since the start, this process's CPU seconds (all its threads), the phase."""
    print(f"TL {time.time() - START:7.3f} cpu {time.process_time():6.3f} {text}", file=sys.stderr, flush=True)


def wrap(owner, name):
    function = getattr(owner, name)

    def timed(*args, **kwargs):
        mark(f"> {owner.__name__}.{name}")
        try:
            return function(*args, **kwargs)
        finally:
            mark(f"< {owner.__name__}.{name}")
    setattr(owner, name, timed)


def watch_exits(graph_module):
    """Marks each node's exit once the graph interrupts them."""
    interrupt = graph_module.Graph.interrupt

    def timed(self):
        mark("graph.interrupt")
        if not getattr(self, "_timeline_watched", False):
            self._timeline_watched = True
            left = {name: proc for name, (proc, _) in self.processes.items()}

            def watch():
                while left:
                    for name, proc in list(left.items()):
                        if proc.poll() is not None:
                            mark(f"exited {name} ({proc.returncode})")
                            del left[name]
                    time.sleep(0.01)
            threading.Thread(target=watch, daemon=True).start()
        return interrupt(self)
    graph_module.Graph.interrupt = timed


def main():
    mark("python up")
    from autocal import forkserver
    forkserver.start_early(["autocal", *sys.argv[1:]])   # as the autocal executable does
    mark("fork server started")
    from autocal import cli, client, commands, graph, store_commands, verify
    mark("autocal imported")
    for owner, name in ((commands, "_plan"), (commands, "_check_error_model"), (store_commands, "runs_before"),
                        (commands._Rig, "start"), (commands._Rig, "wait_ports"), (commands, "_check_hardware"),
                        (client.RigClient, "__init__"), (client.RigClient, "send_goal"),
                        (client.RigClient, "result"), (client.RigClient, "close"),
                        (store_commands, "record_run_file"), (commands, "_report_run"), (verify, "_certificate"),
                        (commands._Rig, "stop"), (commands, "_finish_run")):
        wrap(owner, name)
    watch_exits(graph)
    code = cli.main(sys.argv[1:])
    mark("command returned")
    sys.stdout.flush()
    os._exit(code or 0)


if __name__ == "__main__":
    main()

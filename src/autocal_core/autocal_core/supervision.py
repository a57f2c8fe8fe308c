"""A node started by `autocal` ends with it, in any way it ends (SIGKILL included): docs/contracts.md.

`autocal` (autocal.graph) names itself in the child's environment (PARENT_ENV) and each node's executable calls
die_with_parent() first thing: the kernel then sends SIGTERM to the node when the thread that started it ends,
and the node shuts down as on Ctrl-C (the table node sends AB first). Done in the child, not in a preexec_fn of
the parent: a preexec_fn makes every start a full fork of the command (7 to 10 ms each, five on the run's
start-up path) and runs Python between fork and exec in a process that has threads. A node started by hand
(`ros2 run`, no PARENT_ENV) is unaffected.
"""

import ctypes
import os
import signal

PARENT_ENV = "AUTOCAL_PARENT_PID"
# Linux prctl(2): the signal a process gets when the thread that started it ends.
_PR_SET_PDEATHSIG = 1


def die_with_parent(environ=os.environ):
    """SIGTERM to this process when the process named in PARENT_ENV ends; at once when it has ended already.

    The variable is removed, so a process this one starts is not tied to a parent it does not have. Returns
    True when the tie was made.
    """
    parent = environ.pop(PARENT_ENV, None)
    if not parent:
        return False
    libc = ctypes.CDLL(None, use_errno=True)   # the process's own symbols: find_library would run ldconfig
    if libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), f"prctl(PR_SET_PDEATHSIG): {os.strerror(ctypes.get_errno())}")
    # The parent may have ended between this process's start and the prctl: it has been reparented then.
    if str(os.getppid()) != parent:
        os.kill(os.getpid(), signal.SIGTERM)
    return True

"""A program that dies with the process that started it, even when that process is killed.

``python -m tools.lifeline PARENT_PID PROGRAM ARGS...`` asks Linux to send it SIGTERM when the
thread that started it exits (``prctl(PR_SET_PDEATHSIG)``, which survives ``exec``), checks that its
parent is still ``PARENT_PID`` (it may have died before the lifeline was tied), and becomes
``PROGRAM`` by ``exec``: the same PID, so the launcher stops it as any other.  A campaign worker that
dies (SIGKILL, out of memory, a lost machine) takes its stack's programs with it: no orphan flies on.

Elsewhere than Linux the lifeline is not tied (there is no portable equivalent) and the program
just starts; the launchers still stop it on every orderly exit.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys

PR_SET_PDEATHSIG = 1  # linux/prctl.h


def command(parent_pid: int, cmd: list[str]) -> list[str]:
    """``cmd`` started through the lifeline, bound to ``parent_pid``."""
    return [sys.executable, "-m", "tools.lifeline", str(parent_pid), *cmd]


def tie(parent_pid: int) -> bool:
    """SIGTERM to this process when its parent goes; False where Linux's prctl is not available."""
    if not sys.platform.startswith("linux"):
        return False
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0) != 0:
        return False
    if os.getppid() != parent_pid:  # the parent died before the lifeline was tied
        os._exit(1)
    return True


def main(argv: list[str]) -> None:
    if len(argv) < 2:
        sys.exit("usage: python -m tools.lifeline PARENT_PID PROGRAM [ARGS...]")
    tie(int(argv[0]))
    os.execv(argv[1], argv[1:])


if __name__ == "__main__":
    main(sys.argv[1:])

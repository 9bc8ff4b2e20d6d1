"""A ``robolab`` command in a child process that does something as its training episode N
begins (test_train_cli, test_sweep): a signal at a moment fixed by the run, not by how fast
the machine got there. The sweep's workers are forked on Linux, so they share the patch."""

from __future__ import annotations

import sys
import textwrap

_AT_EPISODE = """
import os, signal, sys, time
from robolab.cli import main
from robolab.training.tabular import loop as train
real, count = train.run_episode, [0]
def run_episode(env, agent):
    count[0] += 1
    if count[0] == int(sys.argv[1]):
{action}
    return real(env, agent)
train.run_episode = run_episode
sys.exit(main(sys.argv[2:]))
"""

KILL_9 = "os.kill(os.getpid(), signal.SIGKILL)"


def hold_for_ctrl_c(held: str) -> str:
    """Leave a file named by the pid in ``held``, wait there for a SIGINT (as a sweep passes
    on a Ctrl-C to its trials), then hand it to the run's own handler: the episode runs and
    the run stops after it."""
    return f"""
got = []
previous = signal.signal(signal.SIGINT, lambda signum, frame: got.append(signum))
open(os.path.join({held!r}, str(os.getpid())), "w").close()
while not got:
    time.sleep(0.01)
signal.signal(signal.SIGINT, previous)
os.kill(os.getpid(), signal.SIGINT)
"""


def at_episode(n: int, action: str) -> list[str]:
    """The start of a command line, ``robolab`` followed by its subcommand and arguments, that
    runs ``action`` (Python, with ``os``, ``signal`` and ``time``) as each process's training
    episode ``n`` begins."""
    code = _AT_EPISODE.format(action=textwrap.indent(action.strip(), " " * 8))
    return [sys.executable, "-c", code, str(n)]

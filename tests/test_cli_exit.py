"""The `gebt` program's exit (`gebt.cli.run`): it skips the interpreter's teardown, but not what the teardown
would have done that a user sees: exit handlers, buffered output, threads still at work, the exit status."""

import subprocess
import sys

import pytest

PROGRAM = """
import atexit, sys, threading, time
from gebt import cli
atexit.register(lambda: print("exit handler ran", file=sys.stderr))
if "--thread" in sys.argv:
    sys.argv.remove("--thread")
    def late():
        time.sleep(0.5)
        print("thread finished", file=sys.stderr)
    threading.Thread(target=late).start()
sys.stdout.write("buffered, no newline")  # flushed by the exit, not by a newline
sys.argv = ["gebt", *sys.argv[1:]]
cli.run()
"""


def gebt(*args):
    return subprocess.run([sys.executable, "-c", PROGRAM, *args], capture_output=True, text=True, timeout=300)


def test_a_command_s_output_exit_handlers_and_status_survive_the_fast_exit():
    r = gebt("show", "baseline")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("buffered, no newline") and "action speed=0.3" in r.stdout
    assert r.stderr == "exit handler ran\n"


@pytest.mark.parametrize("args, status, message", [
    (["show", "none.bt"], 2, "error: none.bt: no such tree file"),  # the command's own error
    (["nonsense"], 2, "No such command 'nonsense'."),  # click's
    ([], 2, "Usage:"),  # no command: the help, and click's status for it
])
def test_the_exit_status_is_the_command_s(args, status, message):
    r = gebt(*args)
    assert r.returncode == status, r.stderr
    assert message in r.stderr + r.stdout
    assert r.stderr.endswith("exit handler ran\n")


def test_a_thread_still_at_work_is_waited_for():
    r = gebt("--thread", "show", "baseline")
    assert r.returncode == 0, r.stderr
    assert "thread finished" in r.stderr and r.stderr.endswith("exit handler ran\n")

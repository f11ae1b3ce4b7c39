"""gebt.progress: the one progress display of evolve, compare and study."""

import subprocess
import sys


def test_a_disabled_display_draws_nothing_and_imports_no_rich():
    probe = ("import sys\nfrom gebt.progress import Progress\n"
             "with Progress(False, ('bar', 'count')) as bar:\n"
             "    task = bar.add('x', 3)\n    bar.advance(task)\n    bar.update(task, completed=2)\n"
             "    bar.print('a line')\n"
             "print(task, bar.shown, 'rich.progress' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert out.stdout == "None False False\n" and out.stderr == ""


def test_an_enabled_display_shows_its_columns_on_stderr_only(capsys):
    from gebt.progress import Progress

    with Progress(True, ("runs", "count", "{task.fields[state]}", "bar", "elapsed")) as bar:
        task = bar.add("study", 4, state="")
        bar.update(task, completed=3, state="3 done, 1 running")
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "runs" in captured.err and "3/4" in captured.err and "3 done, 1 running" in captured.err

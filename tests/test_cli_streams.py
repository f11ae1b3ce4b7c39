"""The CLI when its reader goes away (`| head`) or the user presses Ctrl-C in the middle of a kernel call."""

import subprocess
import sys
from pathlib import Path

DRIVER = Path(__file__).with_name("fault_driver.py")


def test_a_closed_pipe_still_leaves_the_results(tmp_path):
    out = tmp_path / "cmp"
    r = subprocess.run(f"{sys.executable} -m gebt.cli compare baseline sgba --maps 2 --duration 5 "
                       f"--resamples 200 -o {out} | head -c 10", shell=True, capture_output=True, text=True)
    assert "Traceback" not in r.stderr and "Exception" not in r.stderr, r.stderr
    assert (out / "results.csv").is_file() and (out / "summary.json").is_file()


def test_ctrl_c_inside_a_kernel_call_is_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "cmp"
    r = subprocess.run([sys.executable, str(DRIVER), "kernel", "1", "INT", "compare", "baseline", "sgba", "--maps", "40",
                        "--duration", "60", "--resamples", "200", "-o", str(out)], capture_output=True, text=True)
    assert r.returncode == 130, (r.returncode, r.stderr)
    assert r.stderr.strip().splitlines() == [f"interrupted: nothing was written to {out}; run the command again "
                                             "to compare"], r.stderr
    assert not out.exists()

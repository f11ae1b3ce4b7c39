"""The first run compiles only what it flies, and a run folder's files are written behind the generations."""

import os
import subprocess
import sys
import threading

import pytest

from gebt.sim import kernel as K
from gebt.errors import GebtError
from gebt.fileio import Writer

FIRST_RUN = """
import gebt.sgba as S, gebt.tasks.navigation as N, gebt.sim.kernel as K
from gebt.sim.simulation import kernels_cached
from gebt.evolution import evolve
evolve(population=4, generations=2, duration=0.5, progress=False)
others = [f for f in (S.sgba_command, S.sgba_nav_step, S.sgba_nav_init, N.walls_crossed_lanes) if f.signatures]
print(len(others), kernels_cached(), kernels_cached("navigation"), kernels_cached(perturb="crazyflie"),
      K.flyer_cached(K.TASK_WALL_FOLLOWING, K.CTRL_BT), K.flyer_cached(K.TASK_WALL_FOLLOWING, K.CTRL_SGBA))
"""


def test_a_wall_following_evolution_compiles_neither_navigation_nor_sgba(tmp_path):
    # an empty numba cache: everything the run needs is compiled here, and nothing else
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    r = subprocess.run([sys.executable, "-c", FIRST_RUN], capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["0", "True", "False", "False", "True", "False"]


def test_the_fly_variants_have_cache_files_of_their_own():
    names = {K._flyer_callback(t, k, p, r)._cache._cache_file._index_name
             for t in (K.TASK_WALL_FOLLOWING, K.TASK_NAVIGATION) for k in K.CONTROLLER_KINDS
             for p in (False, True) for r in (False, True)}
    assert len(names) == 2 * len(K.CONTROLLER_KINDS) * 4


def test_writer_writes_in_order_in_its_own_thread(tmp_path):
    seen = []
    import gebt.fileio as F

    real = F.write_bytes

    def spy(path, data):
        seen.append((path.name, threading.current_thread().name))
        return real(path, data)

    F.write_bytes = spy
    try:
        with Writer() as w:
            for i in range(20):
                w.write_text(tmp_path / f"f{i}", str(i))
            w.flush()
            assert [(tmp_path / f"f{i}").read_text() for i in range(20)] == [str(i) for i in range(20)]
    finally:
        F.write_bytes = real
    assert [name for name, _ in seen] == [f"f{i}" for i in range(20)]
    assert {thread for _, thread in seen} == {"gebt-writer"}


def test_writer_says_when_a_file_could_not_be_written(tmp_path):
    (tmp_path / "dir").mkdir()
    w = Writer()
    w.write_text(tmp_path / "dir", "x")  # a folder: write_bytes refuses it
    w.write_text(tmp_path / "after", "y")
    with pytest.raises(GebtError, match="is a folder"):
        w.flush()
    assert not (tmp_path / "after").exists()  # nothing after a failed file
    w.close()
    with pytest.raises(GebtError, match="is a folder"):
        with Writer() as w2:
            w2.write_text(tmp_path / "dir", "x")

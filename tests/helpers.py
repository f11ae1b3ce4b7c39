"""Helpers the tests share (importable: `from helpers import ...`)."""


def random_trees(n: int, seed: int = 0, flat: bool = False) -> list:
    """The trees (`flat`: their flat forms) of `n` random 2000-bit genotypes of the default mapper."""
    import numpy as np

    from gebt.mapping import Mapper

    mapper = Mapper()
    rng = np.random.default_rng(seed)
    decoded = [mapper.decode(rng.integers(0, 2, 2000)) for _ in range(n)]
    return [d.flat if flat else d.tree for d in decoded]


def largest_random_trees(count: int, seed: int, pool: int) -> list:
    """The `count` largest distinct trees of `pool` random genotypes (random trees are mostly tiny), largest
    first, ties by their text."""
    from gebt.trees import format_tree, size

    return sorted(set(random_trees(pool, seed)), key=lambda t: (-size(t), format_tree(t)))[:count]


def mutants(n: int, seed: int = 0, flips: int = 8) -> list:
    """`n` trees from the baseline's genotypes (encoding seed k for the k-th) with `flips` random bits flipped."""
    import numpy as np

    from gebt import load_tree
    from gebt.mapping import Mapper

    rng = np.random.default_rng(seed)
    mapper = Mapper()
    out = []
    for k in range(n):
        bits = mapper.encode(load_tree("baseline"), seed=k).copy()
        bits[rng.choice(bits.size, flips, replace=False)] ^= 1
        out.append(mapper.decode(bits).tree)
    return out


def interrupting(evaluate, at_call: int = 4):
    """`evaluate` that raises KeyboardInterrupt at its `at_call`-th call (a Ctrl-C during that generation:
    with the default call per generation, the 4th call is generation 3, so the checkpoint holds generation 2)."""
    calls = [0]

    def wrapped(flats, seeds):
        calls[0] += 1
        if calls[0] == at_call:
            raise KeyboardInterrupt
        return evaluate(flats, seeds)

    return wrapped


def require(*names: str, install: str) -> str:
    """The path of the first of `names` on PATH. A tool pip cannot install (a browser, a C++ toolchain) is
    optional on a developer's machine, whose tests then skip with one line saying what to install, and
    required in CI (CI=true), whose .ci/run installs it: there a missing tool fails the test."""
    import os
    import shutil

    import pytest

    for name in names:
        path = shutil.which(name)
        if path:
            return path
    message = f"{names[0]} not found: {install}"
    if os.environ.get("CI") == "true":
        pytest.fail(message + " (required under CI=true)")
    pytest.skip(message)


def run(*args):
    """`gebt ARGS...` in-process (click's runner; arguments turned into strings): the Result."""
    from click.testing import CliRunner

    from gebt.cli import main

    return CliRunner().invoke(main, [str(a) for a in args])


def refused(result, *words):
    """Assert a command was refused as every bad input is: one `error: ...` line naming `words`, exit code 2,
    no traceback."""
    lines = result.output.strip().splitlines()
    assert result.exit_code == 2, result.output
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    assert "Traceback" not in result.output and isinstance(result.exception, SystemExit)
    for w in words:
        assert w in lines[0], lines[0]

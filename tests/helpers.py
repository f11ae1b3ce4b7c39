"""Helpers the tests share (importable: `from helpers import ...`)."""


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

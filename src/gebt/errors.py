"""The one exception type users see: a clear, one-line reason, turned into an exit code by the CLI."""


class GebtError(Exception):
    """A problem with the user's input or files; its message is one line that names the problem."""


def check_memory(need: float, what: str) -> None:
    """Refuse `what` (e.g. "2 controllers on 10,000,000 maps") when it needs about `need` bytes, more than
    this machine's memory: a clear error up front, not minutes of growth and then the kernel's OOM killer."""
    import os

    try:
        have = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # not POSIX: no figure to check against
        return
    if need > have:
        raise GebtError(f"{what} needs about {need / 2**30:,.0f} GiB of memory; this machine has "
                        f"{have / 2**30:,.0f} GiB")

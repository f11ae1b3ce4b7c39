"""Atomic writes of the plain files users keep (trees, maps, runs, results): all or nothing on disk."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from .errors import GebtError

_UMASK = os.umask(0o022)
os.umask(_UMASK)


def read_text(path: str | os.PathLike, what: str = "file", shown: str | None = None) -> str:
    """A UTF-8 text file's contents; a missing, unreadable or binary file raises GebtError naming it as
    `shown` (default: the path), e.g. "x.bt: no such tree file"."""
    path = Path(path)
    shown = str(path) if shown is None else shown
    if not path.is_file():
        raise GebtError(f"{shown}: no such {what}")
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise GebtError(f"{shown}: not a text file (not UTF-8)") from None
    except OSError as e:
        raise GebtError(f"{shown}: cannot read ({e.strerror or e})") from None


def read_toml(path: str | os.PathLike, what: str = "file") -> dict:
    """A TOML file's tables (read_text's refusals, and one line for a file that is not TOML)."""
    import tomllib

    try:
        return tomllib.loads(read_text(path, what))
    except tomllib.TOMLDecodeError as e:
        raise GebtError(f"{path}: not valid TOML ({e})") from None


RUN_CONFIG_CORE = ("population", "generations", "seed")  # in every config.toml gebt evolve has written


def read_run_config(folder: str | os.PathLike) -> dict:
    """The settings an evolve run folder's config.toml records: its [evolve] table, which gebt has always
    written whole. An empty, truncated or foreign file is named as such, not read as the defaults (which
    would fly the run's tree in another task or call its checkpoint foreign)."""
    path = Path(folder) / "config.toml"
    if not path.is_file():
        raise GebtError(f"{folder}: not a gebt run folder (no config.toml)")
    data = read_toml(path, "config file")
    table = data.get("evolve")
    if not data:
        problem = "is empty"
    elif not isinstance(table, dict):
        problem = "has no [evolve] table"
    elif set(data) != {"evolve"}:
        problem = f"has other tables than [evolve] ({', '.join(sorted(set(data) - {'evolve'}))})"
    elif missing := [k for k in RUN_CONFIG_CORE if k not in table]:
        problem = f"lacks {', '.join(missing)}"
    else:
        return table
    raise GebtError(f"{path}: {problem}, so it is not the configuration gebt evolve wrote (an [evolve] table of "
                    "every setting); the run folder is damaged: restore its config.toml, or start a new run")


def write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write `data` to `path` through a temporary file in the same folder and an atomic rename."""
    path = Path(path)
    if path.is_dir():
        raise GebtError(f"{path}: is a folder; give a file name")
    blocking = next((p for p in path.parents if p.exists() and not p.is_dir()), None)
    if blocking is not None:
        raise GebtError(f"{path}: cannot write ({blocking} is a file, not a folder)")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as e:  # name the user's path, not the temporary one
        raise GebtError(f"{path}: cannot write ({e.strerror or e})") from None
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)  # mkstemp makes 0600; shared files get the usual mode
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as e:
        _remove(tmp)
        raise GebtError(f"{path}: cannot write ({e.strerror or e})") from None
    except BaseException:
        _remove(tmp)
        raise
    return path


def _remove(tmp: str) -> None:
    try:
        os.unlink(tmp)
    except FileNotFoundError:
        pass


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write `text` (UTF-8) to `path` atomically (`write_bytes`)."""
    return write_bytes(path, text.encode("utf-8"))


def write_json(path: str | os.PathLike, obj) -> Path:
    """Write `obj` as indented JSON to `path` atomically."""
    return write_text(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")


def figure_bytes(fig, format: str = "png", **kwargs) -> bytes:
    """A matplotlib figure rendered to bytes; the figure is closed."""
    import io

    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    try:
        fig.savefig(buf, format=format, **kwargs)
    finally:
        plt.close(fig)
    return buf.getvalue()


def save_figure(fig, path: str | os.PathLike, **kwargs) -> Path:
    """Save a matplotlib figure atomically and close it; the format follows the file's suffix."""
    path = Path(path)
    return write_bytes(path, figure_bytes(fig, path.suffix.lstrip(".") or "png", **kwargs))


class Writer:
    """`write_bytes` in a thread of its own, file after file in the order given, so that a caller who does
    not need a file on disk yet (a run's per-generation trees) does not wait for its fsync. `flush()` waits
    until every file given is written and raises the first error any raised; `close()` flushes and ends the
    thread."""

    def __init__(self):
        import queue

        self._queue = queue.Queue()
        self._thread = None
        self._error = None

    def write_text(self, path: str | os.PathLike, text: str) -> None:
        self.write_bytes(path, text.encode("utf-8"))

    def save_figure(self, fig, path: str | os.PathLike, **kwargs) -> None:
        """`save_figure`'s file, rendered here (matplotlib is not thread-safe) and written by the thread."""
        path = Path(path)
        self.write_bytes(path, figure_bytes(fig, path.suffix.lstrip(".") or "png", **kwargs))

    def write_bytes(self, path: str | os.PathLike, data: bytes) -> None:
        if self._error is not None:  # an earlier file failed: say so now, not at the end
            self.flush()
        if self._thread is None:
            import threading

            self._thread = threading.Thread(target=self._run, name="gebt-writer", daemon=True)
            self._thread.start()
        self._queue.put((path, data))

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            try:
                if item is None:
                    return
                if self._error is None:  # after an error, the files that follow it are not written either
                    write_bytes(*item)
            except BaseException as e:  # noqa: BLE001 (raised by flush, in the caller's thread)
                self._error = e
            finally:
                self._queue.task_done()

    def flush(self) -> None:
        if self._thread is not None:
            self._queue.join()
        if self._error is not None:
            error, self._error = self._error, None
            raise error

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *exc):
        try:
            self.close()
        except Exception:
            if exc_type is None:
                raise  # else the error already on its way out says more (and Ctrl-C stays Ctrl-C)
        return False

    def close(self) -> None:
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join()
            self._thread = None
        self.flush()

"""The one exception type users see: a clear, one-line reason, turned into an exit code by the CLI."""


class GebtError(Exception):
    """A problem with the user's input or files; its message is one line that names the problem."""

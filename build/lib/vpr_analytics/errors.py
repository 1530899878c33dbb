"""The one exception type the CLI turns into a one-line `Error: ...` and exit status 1."""


class VprError(Exception):
    """A problem with the user's input or the lake, stated so the user can act on it."""

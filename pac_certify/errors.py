"""The one exception type for bad input, shared by the library, the CLI and the plugins."""

from __future__ import annotations

__all__ = ["InvalidInputError"]


class InvalidInputError(ValueError):
    """Bad input to a public function, file or command-line flag.

    The message names the argument and the offending value (or its position in an array or
    file), e.g. ``delta must lie in (0, 1), got 0.0``. The CLI prints it as one line and exits
    with status 2. The message is always one line (whitespace, e.g. from a third-party
    reader's error text, is collapsed).
    """

    def __init__(self, message: object = "") -> None:
        super().__init__(" ".join(str(message).split()))

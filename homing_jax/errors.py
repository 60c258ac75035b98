"""The error type of mistakes a user can make, and a guard around the user's own code.

``homing-jax`` prints any :class:`UserError` (and the ``KeyError`` / ``ValueError`` of bad keys
and values) as one line, ``homing-jax: error: ...``, with exit code 2 and no traceback; the
Python API raises them as they are.
"""

from __future__ import annotations

import contextlib
import os
import traceback
from collections.abc import Iterator


class UserError(ValueError):
    """A bad input: a missing file, a malformed spec, a wrong value or failing user code.

    The message names the file, key or reward and what is expected. A ``ValueError``, so code
    that already catches bad values catches it too.
    """


class ProcessLostError(RuntimeError):
    """A collective across the processes of a multi-host sweep failed: another process has
    died. Every committed chunk is saved; the message says to resume on every host."""


def _where(exc: BaseException, path: str | None) -> str:
    # The innermost frame in the user's file (else the innermost frame): where to look.
    frames = [
        f for f in traceback.extract_tb(exc.__traceback__) if not f.filename.startswith("<")
    ]  # "<frozen importlib._bootstrap>" says nothing to the user
    if path is not None:
        own = [f for f in frames if os.path.abspath(f.filename) == os.path.abspath(path)]
        frames = own or frames
    if not frames:
        return ""
    f = frames[-1]
    return f"{os.path.basename(f.filename)}:{f.lineno}: "


@contextlib.contextmanager
def user_code(what: str, path: str | None = None) -> Iterator[None]:
    """Re-raise any exception of the user's code run inside as a :class:`UserError`.

    Args:
        what: names the code for the message, e.g. ``"import 'my_rewards.py'"``.
        path: the user's file, so that the message points at its failing line.

    Raises:
        UserError: ``"{what} failed: {file}:{line}: {ExceptionType}: {message}"``.
    """
    try:
        yield
    except UserError:
        raise
    except Exception as e:
        msg = f"{type(e).__name__}: {e}" if str(e) else type(e).__name__
        raise UserError(f"{what} failed: {_where(e, path)}{msg}") from e


__all__ = ["ProcessLostError", "UserError", "user_code"]

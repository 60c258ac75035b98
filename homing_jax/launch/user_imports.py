"""User code named by ``--import`` or a spec's ``imports``: imported, its failures one line."""

from __future__ import annotations

from pathlib import Path

from homing_jax.errors import UserError, user_code
from homing_jax.launch import presets


def import_user_code(entries: list[str] | tuple[str, ...], origin: str = "import") -> None:
    """:func:`presets.import_user_code`, with a missing module or file, or one that raises, as a
    :class:`UserError` naming the entry (``origin`` says where it was asked for).

    Raises:
        UserError: ``"{origin} 'x.py' failed: x.py:3: ZeroDivisionError: ..."``.
    """
    for entry in entries:
        path = entry if entry.endswith(".py") else None
        if path is not None and not Path(path).is_file():
            raise UserError(f"{origin} '{entry}': no such file (expected a .py file)")
        try:
            with user_code(f"{origin} '{entry}'", path):
                presets.import_user_code([entry])
        except UserError as e:
            missing = e.__cause__
            if isinstance(missing, ModuleNotFoundError) and missing.name == entry.split(".")[0]:
                raise UserError(
                    f"{origin} '{entry}': no module named '{missing.name}' (expected an "
                    "importable module name or a .py file)"
                ) from None
            raise

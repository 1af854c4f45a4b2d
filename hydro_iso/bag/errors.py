"""Errors of the bag layer: each one names the file concerned and the reason; and the one
translation of what a damaged file makes a library raise into :class:`BagReadError`.

A truncated or corrupt MCAP makes the mcap library, zstandard and lz4 raise almost anything:
McapError, struct.error, EOFError, KeyError, IndexError, ValueError, OverflowError, MemoryError,
ZstdError, RuntimeError (lz4), and from deep inside the mcap library even TypeError,
AttributeError and AssertionError (e.g. a record cut inside a length prefix).  The last three are
also what a bug in this project raises, and a bug must never reach the user as "corrupt bag":
:func:`is_damage` takes them for damage only when the innermost frame that raised them is the
library's, never this project's.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Final

from mcap.exceptions import McapError

try:
    from zstandard import ZstdError
except ImportError:  # pragma: no cover - mcap installs zstandard
    ZstdError = McapError  # type: ignore[assignment,misc]

#: what damaged data makes a decoder raise (this project's parsing code raises these too)
DATA_ERRORS: Final = (McapError, ValueError, EOFError, OSError, KeyError, IndexError,
                      OverflowError, MemoryError, RuntimeError, ZstdError, struct.error)
#: programming errors: damage only when a decoding library raised them
_BUG_ERRORS: Final = (TypeError, AttributeError, AssertionError)
#: every exception a damaged file may cause; catch these, then ask :func:`is_damage`
MAYBE_DAMAGE: Final = (*DATA_ERRORS, *_BUG_ERRORS)
_LIBRARIES: Final = frozenset({"mcap", "zstandard", "lz4"})


class BagError(Exception):
    """Base class: something is wrong with a bag (``path``) for a stated ``reason``.

    The message is one line (``"<path>: <reason>"``), fit for a CLI's single error line.
    """

    def __init__(self, path: str | Path, reason: str) -> None:
        self.path = Path(path)
        self.reason = " ".join(reason.split())  # one line, whatever a library said
        super().__init__(f"{self.path}: {self.reason}")


class BagReadError(BagError):
    """A bag (or one of its files) is missing, corrupt or truncated."""


class BagSchemaError(BagError):
    """A bag's message schema or encoding cannot be handled (decoded or republished)."""


class BagWriteError(BagError):
    """A bag cannot be written (directory exists, disk full, bad topic, ...)."""


def is_damage(err: BaseException) -> bool:
    """Whether ``err`` (one of :data:`MAYBE_DAMAGE`) comes from damaged data rather than a bug:
    a data error, or a TypeError/AttributeError/AssertionError raised inside mcap, zstandard or
    lz4 (never one raised in this project's own code)."""
    if isinstance(err, DATA_ERRORS):
        return True
    if not isinstance(err, _BUG_ERRORS):
        return False
    tb = err.__traceback__
    if tb is None:
        return False
    while tb.tb_next is not None:
        tb = tb.tb_next
    module = str(tb.tb_frame.f_globals.get("__name__", ""))
    return module.split(".")[0] in _LIBRARIES


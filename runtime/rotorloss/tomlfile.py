"""Input TOML files (vehicle, world, dispersions), read the same way: at most
1 MiB (a larger file is refused, never read in part), UTF-8, and every way
the parse can fail (a TOML error, bad bytes, nesting too deep) one line of
the caller's error class naming the file."""
from __future__ import annotations

import tomllib
from pathlib import Path

MAX_FILE_BYTES = 1 << 20


def load_toml(path, what, error):
    """The mapping of the TOML file ``path``; ``what`` names it in messages
    ("vehicle file"), ``error`` is the exception class raised (one line)."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise error(f"{what} not found: {path}") from None
    except OSError as e:
        raise error(f"cannot read {what} {path}: {e.strerror or e}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise error(f"{what} {path} is larger than {MAX_FILE_BYTES >> 20} MiB")
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise error(f"{what} {path} is not valid TOML: {e}") from None
    except RecursionError:
        raise error(f"{what} {path} is not valid TOML: nested too deeply") from None

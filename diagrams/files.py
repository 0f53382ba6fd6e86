"""Files written whole or not at all.

``atomic_write`` writes under a temporary name beside the final one, flushes
it to disk and renames it, so a reader (or a rerun) sees the whole file or
none of it; a failed write leaves no temporary file and names the file.
"""

import os
from pathlib import Path


def atomic_write(path: Path, write) -> None:
    """Calls write(temporary_path), then renames it to ``path``.

    Raises:
        OSError: naming ``path`` and the cause (``cannot write out/x.svg: no
            space left on device``); the temporary file is removed and
            ``path`` is left as it was.
    """
    path = Path(path)
    temporary = path.with_name(f".{path.name}.partial")
    try:
        write(temporary)
        with open(temporary, "rb+") as file:
            os.fsync(file.fileno())
        os.replace(temporary, path)
    except OSError as error:
        temporary.unlink(missing_ok=True)
        cause = (error.strerror or str(error)).lower()
        failure = OSError(f"cannot write {path}: {cause}")
        failure.errno = error.errno
        raise failure from error
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def write_text(path: Path, text: str) -> None:
    """Writes text atomically."""
    atomic_write(path, lambda temporary: temporary.write_text(text))

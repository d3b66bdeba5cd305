"""Output files written atomically: a run killed half-way leaves no partial file.

Each writer writes a temporary file in the destination's folder and renames
it over the destination (``os.replace`` is atomic on POSIX).
"""

import json
import os
import tempfile
from pathlib import Path

# The process's umask, read once (reading it means setting it).
_UMASK = os.umask(0)
os.umask(_UMASK)


def write_bytes_atomically(data: bytes, filename) -> None:
    """Writes `data` to `filename` through a temporary file and a rename."""
    filename = Path(filename)
    filename.parent.mkdir(parents=True, exist_ok=True)
    fd, temporary = tempfile.mkstemp(dir=filename.parent, prefix=f".{filename.name}.")
    try:
        with os.fdopen(fd, "wb") as stream:
            # mkstemp creates the file private (0600); give it the mode an
            # ordinary open() would.
            os.chmod(temporary, 0o666 & ~_UMASK)
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, filename)
    except BaseException:
        os.unlink(temporary)
        raise


def write_text_atomically(text: str, filename) -> None:
    """Writes `text` (UTF-8) to `filename` atomically."""
    write_bytes_atomically(text.encode("utf-8"), filename)


def write_json_atomically(data, filename) -> None:
    """Writes `data` as indented JSON to `filename` atomically."""
    write_text_atomically(json.dumps(data, indent=2) + "\n", filename)


class OutputFolderError(ValueError):
    """An output folder that cannot be created or written; one sentence."""


def prepare_output_folder(output, flag: str = "--output") -> Path:
    """Creates the output folder before anything is simulated.

    Raises:
        OutputFolderError: it cannot be created or is not writable, naming
            the flag.
    """
    folder = Path(output)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        reason = error.strerror or type(error).__name__
        raise OutputFolderError(
            f"{flag}: cannot create the folder {folder}: {reason}"
        ) from None
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputFolderError(f"{flag}: the folder {folder} is not writable")
    return folder

"""Reading the files a user names: a vehicle file, a scenario, an uncertainty file, a PSD table,
a measured guideway profile. One reader for all, so every one of them is refused the same way
when it is not what it must be: a named error for a file that cannot be read, is not a regular
file, is larger than such a file can be, or is not UTF-8 text (never a ``UnicodeDecodeError``,
never memory exhausted by a huge file)."""
from __future__ import annotations

from pathlib import Path

#: the largest configuration file (vehicle, scenario, uncertainty, PSD table) read, bytes
MAX_CONFIG_BYTES = 1 << 20
#: the largest measured guideway profile read, bytes (a table of samples may be long)
MAX_TABLE_BYTES = 64 << 20


def read_text(path, what: str, error, max_bytes: int = MAX_CONFIG_BYTES) -> str:
    """The text of ``path``; ``error`` (a MaglevError class) names the file and what is wrong.
    ``what`` says which kind of file it is, e.g. ``"scenario file"``."""
    path = Path(path)
    try:
        if not path.is_file():
            if path.exists():
                raise error(f"{path}: cannot read {what} (not a regular file)")
            raise error(f"{path}: cannot read {what} (No such file or directory)")
        size = path.stat().st_size
        if size > max_bytes:
            raise error(f"{path}: {size} bytes is larger than a {what} can be (at most {max_bytes})")
        data = path.read_bytes()
    except OSError as exc:
        raise error(f"{path}: cannot read {what} ({exc.strerror})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not a UTF-8 text file (byte {exc.start}: {exc.reason}); a {what} "
                    "is text") from None
    if "\x00" in text:
        raise error(f"{path}: holds NUL bytes; a {what} is text")
    return text


def output_folder(path, error, flag: str = "--out") -> Path:
    """The folder ``path`` where a command writes its files, made if missing; ``error`` (a
    MaglevError class) names it when it is an existing file or cannot be made."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise error(f"{flag} {out}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise error(f"{flag} {out}: cannot create the folder ({exc.strerror})") from None
    return out

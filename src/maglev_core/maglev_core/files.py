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


def load_yaml(text: str, path, what: str, error):
    """The YAML document ``text`` (of ``path``, a ``what``) with safe types only; a key given
    twice in one mapping is an error naming it and its line (YAML would keep the last one
    silently, so a file that says a value twice says nothing for sure)."""
    import yaml
    base = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

    class _Loader(base):  # noqa: D401 - a loader that refuses duplicate keys
        pass

    def mapping(loader, node, deep=False):
        seen = {}
        for key_node, _ in node.value:
            key = loader.construct_object(key_node, deep=deep)
            try:
                hash(key)
            except TypeError:
                continue          # the base constructor says what is wrong with it
            if key in seen:
                raise error(f"{path}: key {key!r} is given twice in one mapping (lines "
                            f"{seen[key] + 1} and {key_node.start_mark.line + 1}) of this {what}")
            seen[key] = key_node.start_mark.line
        return base.construct_mapping(loader, node, deep=deep)

    _Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, mapping)
    try:
        return yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as exc:
        raise error(f"{path}: not valid YAML ({exc})") from None

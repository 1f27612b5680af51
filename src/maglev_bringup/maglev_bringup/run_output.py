"""``maglev run``'s output folder: made ready without deleting anything a run did not write,
and the summary written into room reserved at the start (so a disk that fills during the run
still gets it)."""
from __future__ import annotations

import os
import re
from pathlib import Path

from maglev_core import jsonio
from maglev_core.errors import MaglevError
from maglev_core.files import output_folder
from maglev_bringup.system import RECORDER_STATS, RECORDING_DIR, recording_paths


class RunError(MaglevError, RuntimeError):
    """A run that could not be made or finished: names the file, node or reason."""


#: written in an output folder by maglev run: it says the folder's run files are maglev run's
RUN_MARK = ".maglev_run"
#: the files maglev run writes in its output folder (besides the recording and <node>.log)
RUN_FILES = ("plant_history.npz", "plant_history.npz.part", "monitor_result.json", "summary.json",
             RECORDER_STATS, "commands.json")
#: what a recording folder of maglev run holds
_BAG_FILE = re.compile(r"(recording_\d+\.mcap|metadata\.yaml)")


def prepare_output(out: Path, record: bool, overwrite: bool = False) -> list:
    """Make ``out`` ready for a run without deleting anything the run did not write: the files
    of an earlier maglev run there (the folder carries RUN_MARK) are replaced; files of those
    names that something else wrote are replaced only with ``overwrite``; a recording folder is
    emptied of its bag files only (never removed: it may be a mount point), and one that holds
    anything else is refused. Returns the files removed. :class:`RunError` names what is in
    the way; nothing is deleted then."""
    out = output_folder(out, RunError)
    ours = (out / RUN_MARK).is_file()
    old = [out / n for n in RUN_FILES if (out / n).exists()]
    bag_dir = recording_paths(out)[0]
    bag = []
    if record and bag_dir.exists():
        if not bag_dir.is_dir():
            raise RunError(f"{bag_dir}: exists and is not a folder; nothing was deleted")
        entries = sorted(bag_dir.iterdir())
        foreign = [p.name for p in entries if not (p.is_file() and _BAG_FILE.fullmatch(p.name))]
        if foreign:
            raise RunError(f"{bag_dir} holds files a maglev run does not write ({', '.join(foreign[:5])}"
                           f"{' ...' if len(foreign) > 5 else ''}); choose another --out (nothing was deleted)")
        bag = entries
    if (old or bag) and not (ours or overwrite):
        names = [p.name for p in old] + [f"{RECORDING_DIR}/{p.name}" for p in bag]
        raise RunError(f"--out {out} holds {', '.join(names[:6])}{' ...' if len(names) > 6 else ''}, not "
                       "written by maglev run; choose another --out or pass --overwrite (nothing was deleted)")
    for p in old + bag:
        p.unlink()
    (out / RUN_MARK).write_text(jsonio.dumps({"written_by": "maglev run", "files": list(RUN_FILES),
                                              "recording": RECORDING_DIR}) + "\n")
    reserve_summary(out / "summary.json")
    return old + bag


#: the room kept for summary.json from the start of a run (bytes): the run's end writes into it,
#: so a disk that fills during the run still gets the summary of what was kept
SUMMARY_RESERVE_BYTES = 256 * 1024


def reserve_summary(path: Path):
    """A placeholder summary (valid JSON: the run has not ended), padded to SUMMARY_RESERVE_BYTES."""
    head = jsonio.dumps({"status": "running", "note": "maglev run writes its summary here at the end"})
    with open(path, "w") as f:
        f.write(head + " " * max(0, SUMMARY_RESERVE_BYTES - len(head) - 1) + "\n")
        f.flush()
        os.fsync(f.fileno())


def write_summary(path: Path, text: str):
    """Write the summary into the room reserved for it (no new disk space needed while it fits);
    :class:`RunError` names the file when it cannot be written."""
    data = (text + "\n").encode()
    try:
        if path.exists() and len(data) <= path.stat().st_size:
            with open(path, "r+b") as f:
                f.write(data)
                f.truncate(len(data))
        else:
            path.write_bytes(data)
    except OSError as exc:
        raise RunError(f"{path}: the summary cannot be written: {exc}") from exc

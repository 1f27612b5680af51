"""``maglev history FILE``: what a plant history holds, and recovery after a killed plant.

The plant streams its history to ``FILE.part`` as it runs and writes ``FILE`` (.npz) when
it stops cleanly (:mod:`maglev_sim.history`). A plant killed with SIGKILL (or stopped
past ``ros2 launch``'s escalation) leaves only the stream: ``maglev history FILE`` reads
it up to its last flushed block, ``--recover`` writes ``FILE`` from it.
"""
from __future__ import annotations


from maglev_core import jsonio
from maglev_bringup.cli_common import CliError


def register(sub):
    p = sub.add_parser("history", help="summarise a plant history file (.npz, or the stream a "
                                       "killed plant left); --recover writes the .npz from the stream")
    p.add_argument("file", metavar="FILE", help="the plant's history_file (e.g. OUT/plant_history.npz)")
    p.add_argument("--recover", action="store_true",
                   help="write FILE from FILE.part (a killed plant's stream), up to its last flush")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=_history)


def _history(args):
    from maglev_sim.history import HistoryError, read_history, recover, stream_path
    try:
        if args.recover:
            if recover(args.file) is None:
                raise CliError(f"maglev history: {stream_path(args.file)}: no stream to recover "
                               "(the plant closed its history, or never started)")
        arrays, meta = read_history(args.file)
    except HistoryError as exc:
        raise CliError(f"maglev history: {exc}") from None
    t = arrays["t"]
    out = {"file": str(args.file), "rows": int(len(t)),
           "t_first_s": float(t[0]) if len(t) else None, "t_last_s": float(t[-1]) if len(t) else None,
           "complete": bool(meta.get("history_complete", True)), "status": meta.get("status"),
           "steps": meta.get("steps"), "published": (meta.get("published") or {}).get("/clock"),
           "error": meta.get("error")}
    if args.json:
        print(jsonio.dumps(out, indent=1))
    else:
        span = "" if not len(t) else f", t = {out['t_first_s']:.3f} .. {out['t_last_s']:.3f} s"
        print(f"{out['file']}: {out['rows']} samples{span}; "
              + ("complete" if out["complete"] else "INCOMPLETE (the plant was killed)")
              + f", status {out['status']}"
              + (f", {out['published']} steps published" if out["published"] is not None else ""))
        if out["error"]:
            print(f"  {out['error']}")
    return 0

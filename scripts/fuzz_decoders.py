#!/usr/bin/env python3
"""Fuzz the decoders of bytes from outside (issue 24, part 5) with atheris (libFuzzer for Python).

Targets:

``cdr``
    every parser of the contract's types (``maglev_interfaces.cdr.PARSERS``: JointState, Clock,
    Float64, String, Float64MultiArray, WrenchStamped, TwistStamped, DiagnosticArray), the nodes'
    raw gaps decoder (``codecs.JointStateCodec.decode``, the 16 magnets' names, any order) and the
    clock decoder (``codecs.ClockCodec.decode``); the first byte of an input picks the decoder;
``mcap``
    the log reader (``maglev_log.mcap_log.LogReader``: every record, every message) and the log
    loader of ``maglev analyze`` (``maglev_log.log_data.load_log``) on the input as a ``.mcap``
    file.

Every input must give a result or a named error (``maglev_core.errors.MaglevError``: ``CdrError``,
``LogError``, ...; the raw decoder's refusal reason); anything else is a crash and libFuzzer stops
with the input that made it. Hangs (``-timeout``, s per input) and memory (``-rss_limit_mb``) are
libFuzzer's checks. The corpus starts from valid encodings of every type and a small valid log.

    python scripts/fuzz_decoders.py cdr -max_total_time=600        # ten minutes
    python scripts/fuzz_decoders.py mcap -runs=20000 -seed=1       # what the test runs
"""
from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import atheris

with atheris.instrument_imports(include=["maglev_interfaces", "maglev_log"]):
    from maglev_interfaces import cdr, codecs, contract
    from maglev_log import mcap_log
    from maglev_log.log_data import load_log

from maglev_core.errors import MaglevError

_TYPES = sorted(cdr.PARSERS)
#: the first byte of a cdr input picks: a parser of _TYPES, then the raw gaps and clock decoders
_N_DECODERS = len(_TYPES) + 2
_NAMES = contract.magnet_names()
_GAPS = None
_TMP = None


def _gaps_codec():
    global _GAPS
    if _GAPS is None:
        _GAPS = codecs.JointStateCodec(_NAMES, fields=("position", "velocity"), frame_id="fuzz")
    return _GAPS


def one_cdr(data: bytes):
    if not data:
        return
    pick, buf = data[0] % _N_DECODERS, data[1:]
    try:
        if pick < len(_TYPES):
            cdr.PARSERS[_TYPES[pick]](buf)
        elif pick == len(_TYPES):
            codec = _gaps_codec()
            codec.frame_ok(buf)
            ns, vals, why = codec.decode(buf, index={n: i for i, n in enumerate(_NAMES)})
            assert (vals is None) != (why is None), "the decoder gives values or a reason"
        else:
            codecs.ClockCodec.decode(buf)
    except MaglevError:
        pass                          # a named refusal


def one_mcap(data: bytes):
    global _TMP
    if _TMP is None:
        _TMP = Path(tempfile.mkdtemp(prefix="maglev_fuzz_"))
    f = _TMP / "input.mcap"
    f.write_bytes(data)
    try:
        r = mcap_log.LogReader(f)
        for _ in r.messages():
            pass
    except MaglevError:
        pass
    try:
        load_log(f)
    except MaglevError:
        pass


def seeds(kind: str, folder: Path):
    """Valid inputs to start from: every type's encoding (cdr), a small log (mcap)."""
    folder.mkdir(parents=True, exist_ok=True)
    if kind == "cdr":
        names = _NAMES
        enc = {
            "sensor_msgs/msg/JointState": cdr.encode_joint_state(5, names, [0.01] * 16, [0.0] * 16, frame_id="fuzz"),
            "rosgraph_msgs/msg/Clock": cdr.encode_clock(1_000_000),
            "std_msgs/msg/Float64": cdr.encode_float64(1.5),
            "std_msgs/msg/String": cdr.encode_string('{"kp": 1800.0}'),
            "std_msgs/msg/Float64MultiArray": cdr.encode_float64_multiarray([1.0, -2.0], [("eig", 1, 2)]),
            "geometry_msgs/msg/WrenchStamped": cdr.encode_wrench_stamped(7, (0, 0, 1.0), (0, 2.0, 0)),
            "geometry_msgs/msg/TwistStamped": cdr.encode_twist_stamped(7, (100.0, 0, 0)),
            "diagnostic_msgs/msg/DiagnosticArray": cdr.encode_diagnostic_array(
                9, [{"level": 1, "name": "n", "message": "m", "values": {"k": "v"}}]),
        }
        for i, t in enumerate(_TYPES):
            (folder / f"seed_{i}").write_bytes(bytes([i]) + enc[t])
        (folder / "seed_gaps").write_bytes(bytes([len(_TYPES)]) + enc["sensor_msgs/msg/JointState"])
        (folder / "seed_clock").write_bytes(bytes([len(_TYPES) + 1]) + enc["rosgraph_msgs/msg/Clock"])
    else:
        for comp in ("none", "zstd"):             # chunks as they are, and compressed
            with tempfile.TemporaryDirectory() as d:
                w = mcap_log.BagWriter(Path(d) / "seed", compression=comp)
                t = w.add_topic(contract.GAPS, contract.all_topics()[contract.GAPS])
                c = w.add_topic(contract.CLOCK, contract.all_topics()[contract.CLOCK])
                for k in range(3):
                    ns = 1_000_000 * k
                    w.write(t, ns, cdr.encode_joint_state(ns, _NAMES, [0.01] * 16, [0.0] * 16))
                    w.write(c, ns, cdr.encode_clock(ns))
                w.close()
                for f in sorted((Path(d) / "seed").glob("*.mcap")):
                    (folder / f"seed_log_{comp}.mcap").write_bytes(f.read_bytes())


def main(argv=None):
    argv = list(sys.argv if argv is None else argv)
    if len(argv) < 2 or argv[1] not in ("cdr", "mcap"):
        print(__doc__, file=sys.stderr)
        return 2
    kind = argv.pop(1)
    corpus = [a for a in argv[1:] if not a.startswith("-")]
    if not corpus:                            # a fresh corpus of seeds in a scratch folder
        folder = Path(tempfile.mkdtemp(prefix=f"maglev_fuzz_{kind}_"))
        argv.append(str(folder))
    else:
        folder = Path(corpus[0])
    if not folder.is_dir() or not any(folder.iterdir()):
        seeds(kind, folder)                   # an empty corpus starts from the seeds
    if not any(a.startswith("-timeout=") for a in argv):
        argv.append("-timeout=10")
    if not any(a.startswith("-rss_limit_mb=") for a in argv):
        argv.append("-rss_limit_mb=2048")
    if not any(a.startswith("-artifact_prefix=") for a in argv):     # a crash's input, kept
        argv.append(f"-artifact_prefix={tempfile.gettempdir()}/maglev_fuzz_{kind}_")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    atheris.Setup(argv, one_cdr if kind == "cdr" else one_mcap)
    atheris.Fuzz()


if __name__ == "__main__":
    sys.exit(main())

"""Bad bytes (issue 24, part 5): the decoders of bytes from outside, fuzzed with atheris
(libFuzzer for Python; scripts/fuzz_decoders.py, which runs longer on request).

Checked: a bounded, seeded run of each target (cdr: every contract type's parser, the nodes' raw
gaps decoder and the clock decoder; mcap: the log reader and maglev analyze's loader) ends with
every input giving a result or a named error (a crash, a hang over 10 s for one input, or 2 GB
of memory would stop the fuzzer with a non-zero status); and the inputs it found before the
decoders were mended: a short Clock (a struct.error) is a CdrError, and a metadata record that is
no UTF-8 (a UnicodeDecodeError) is skipped, counted and named while the log's messages read on."""
import struct
import subprocess
import sys

import pytest

from maglev_interfaces import cdr, contract
from maglev_interfaces.codecs import ClockCodec

pytest.importorskip("atheris")

SCRIPT = __import__("pathlib").Path(__file__).resolve().parent.parent / "scripts" / "fuzz_decoders.py"


@pytest.mark.parametrize("target,runs", [("cdr", 50000), ("mcap", 20000)])
def test_a_seeded_fuzz_run_finds_no_crash(target, runs, tmp_path):
    p = subprocess.run([sys.executable, str(SCRIPT), target, f"-runs={runs}", "-seed=1",
                        f"-artifact_prefix={tmp_path}/", str(tmp_path / "corpus")],
                       capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-3000:]
    assert f"Done {runs} runs" in p.stderr
    assert not list(tmp_path.glob("crash-*")) and not list(tmp_path.glob("timeout-*"))


def test_the_inputs_the_fuzzer_found(tmp_path):
    with pytest.raises(cdr.CdrError, match="not a serialized Clock"):
        ClockCodec.decode(b"EEB\x00\x01\x00\x00\x00\x00\x00\x12\x00")
    assert ClockCodec.decode(cdr.encode_clock(3_000_000_007)) == 3_000_000_007
    # a log whose metadata record holds a key that is no UTF-8, then a good channel's message
    from maglev_log import mcap_log
    w = mcap_log.BagWriter(tmp_path / "bag", compression="none")
    t = w.add_topic(contract.CLOCK, contract.all_topics()[contract.CLOCK])
    w.write(t, 5, cdr.encode_clock(5))
    w.close()
    f = next((tmp_path / "bag").glob("*.mcap"))
    good = f.read_bytes()
    bad_key = b"\xff\xfe"
    body = struct.pack("<I", 4) + b"meta" + struct.pack("<I", 4 + len(bad_key) + 4 + 1) \
        + struct.pack("<I", len(bad_key)) + bad_key + struct.pack("<I", 1) + b"v"
    record = struct.pack("<BQ", 0x0C, len(body)) + body
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(good[:8] + record + good[8:])          # right after the magic
    r = mcap_log.LogReader(damaged)
    msgs = list(r.messages())
    assert [m[0].topic for m in msgs] == [contract.CLOCK]
    assert r.bad_records == 1 and "malformed metadata record" in r.damaged

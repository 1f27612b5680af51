"""Inside mcap 1.x's ``Writer`` (requirements.txt pins 1.6.0), what the recorder's
:class:`maglev_log.mcap_log.BagWriter` does more cheaply than the library, with the library's
bytes: the chunk indexes kept serialized (:class:`PackedChunkIndexes`) and a message appended in
one pack (:class:`MessageAppender`). Each is set up only on the layout it knows; on another the
library's own path is used."""
from __future__ import annotations

import struct


class PackedChunkIndexes:
    """Stands in for the mcap writer's list of ``ChunkIndex`` objects, which it keeps until
    ``finish()`` writes them into the summary: here each is kept as its serialized record
    (~200 bytes for the default run's 13 channels instead of ~1.35 kB of Python objects).
    The recorder of a run that lasts completes a chunk every second or so (more at 1 MiB of
    messages): its memory grows by ~1 MB an hour instead of ~5-8 MB (issue 16)."""

    def __init__(self):
        self._data = bytearray()
        self.count = 0

    def append(self, index):
        from mcap.data_stream import RecordBuilder
        b = RecordBuilder()
        index.write(b)
        self._data += b.end()
        self.count += 1

    def __len__(self):
        return self.count

    def __iter__(self):
        if self._data:
            yield self          # one write of every record, in order

    def write(self, builder):
        builder.write(bytes(self._data))


def pack_chunk_indexes(writer):
    """Swap ``writer``'s chunk-index list for :class:`PackedChunkIndexes` (mcap 1.x keeps
    it in ``_Writer__chunk_indices``; another layout is left alone)."""
    attr = "_Writer__chunk_indices"
    if isinstance(getattr(writer, attr, None), list) and not getattr(writer, attr):
        setattr(writer, attr, PackedChunkIndexes())


#: a Message record's head: opcode, record length, channel id, sequence, log time, publish time
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
_MESSAGE_OPCODE = 0x05


class MessageAppender:
    """What ``mcap.writer.Writer.add_message`` does with a chunked writer, in one struct pack
    per message: the record appended to the open chunk, its message index entry, the chunk's
    and the file's statistics, the chunk completed past ``chunk_size``. The bytes are the
    library's (tests/test_mcap_fast_append.py compares whole files); about a third of its cost,
    which the recorder pays for each of the ~19,000 messages a second of a three-car run.

    Built by :func:`message_appender` only on the layout of mcap 1.x (requirements.txt pins
    1.6.0); on another layout the writer's own ``add_message`` is used."""

    def __init__(self, writer, builder, stats, chunk_size, finalize):
        self._builder = builder
        self._indices = builder.message_indices
        self._stats = stats
        self._counts = stats.channel_message_counts
        self._chunk_size = chunk_size
        self._finalize = finalize
        self._MessageIndex = packed_message_index()

    def add(self, channel_id: int, log_time: int, data, publish_time: int, sequence: int):
        # the file's and the chunk's time ranges are widened written out, not by a helper: this
        # runs for every message of the run (a call costs a tenth of it)
        stats, b = self._stats, self._builder
        if stats.message_count == 0:
            stats.message_start_time = log_time
        elif log_time < stats.message_start_time:
            stats.message_start_time = log_time
        if log_time > stats.message_end_time:
            stats.message_end_time = log_time
        self._counts[channel_id] += 1
        stats.message_count += 1
        if b.num_messages == 0:
            b.message_start_time = log_time
        elif log_time < b.message_start_time:
            b.message_start_time = log_time
        if log_time > b.message_end_time:
            b.message_end_time = log_time
        buf = b.record_writer._buffer      # (a completed chunk's reset gives it a new one)
        index = self._indices.get(channel_id)
        if not index:
            index = self._indices[channel_id] = self._MessageIndex(channel_id=channel_id, records=[])
        index.records.append((log_time, buf.tell()))
        b.num_messages += 1
        buf.write(_MESSAGE_HEAD.pack(_MESSAGE_OPCODE, 22 + len(data), channel_id, sequence, log_time,
                                     publish_time))
        buf.write(data)
        if buf.tell() > self._chunk_size:
            self._finalize()


def packed_message_index():
    """mcap's ``MessageIndex`` whose entries are written in one pack (the same bytes)."""
    from mcap.opcode import Opcode
    from mcap.records import MessageIndex
    import numpy as np

    class PackedMessageIndex(MessageIndex):
        def write(self, stream):
            stream.start_record(Opcode.MESSAGE_INDEX)
            stream.write2(self.channel_id)
            stream.write4(len(self.records) * 16)
            stream.write(np.asarray(self.records, dtype="<u8").tobytes())
            stream.finish_record()
    return PackedMessageIndex


def message_appender(writer):
    """A :class:`MessageAppender` of ``writer`` (started, chunked), or None when its internals
    are not mcap 1.x's (then ``add_message`` it is)."""
    from io import BytesIO
    builder = getattr(writer, "_Writer__chunk_builder", None)
    stats = getattr(writer, "_Writer__statistics", None)
    size = getattr(writer, "_Writer__chunk_size", None)
    finalize = getattr(writer, "_Writer__finalize_chunk", None)
    rw = getattr(builder, "record_writer", None)
    if (builder is None or stats is None or not isinstance(size, int) or finalize is None
            or not isinstance(getattr(rw, "_buffer", None), BytesIO)
            or not isinstance(getattr(builder, "message_indices", None), dict)
            or not all(hasattr(builder, a) for a in ("num_messages", "message_start_time", "message_end_time"))
            or not all(hasattr(stats, a) for a in ("message_count", "message_start_time", "message_end_time",
                                                   "channel_message_counts"))):
        return None
    return MessageAppender(writer, builder, stats, size, finalize)

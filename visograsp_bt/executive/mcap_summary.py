"""Read an MCAP file's topics, counts and time range, also when it has no footer; rewrite such a file.

A recording whose process was killed (SIGKILL, power loss) ends after its last complete record: no
summary section, no index, no footer, and readers that start from the footer refuse it.
:func:`summarise_mcap` then reads it front to back and keeps every record up to the first incomplete
one (:attr:`McapSummary.complete` is False and :attr:`McapSummary.note` says what was recovered);
:func:`recover_mcap` writes those records into a new, indexed file (``visograsp logs recover``).
"""

from __future__ import annotations

import struct
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from visograsp_bt.errors import UserInputError

NS_PER_S = 1e9

READ_ERRORS = (McapError, ValueError, EOFError, KeyError, AssertionError, struct.error)
"""What the mcap package raises on a damaged or cut record."""


@dataclass(frozen=True)
class TopicSummary:
    """One channel of the file."""

    topic: str
    schema: str
    encoding: str
    count: int


@dataclass(frozen=True)
class McapSummary:
    """Topics, counts and the log-time range (s) of a recording.

    Attributes:
        complete: the file has its summary and footer (it was closed).
        note: for an incomplete file, what could be read and where it ends.

    """

    topics: tuple[TopicSummary, ...]
    message_count: int
    start_s: float
    end_s: float
    complete: bool = True
    note: str = ""


@dataclass
class _Scan:
    """Records read front to back."""

    schemas: dict[int, Schema]
    channels: dict[int, Channel]
    counts: Counter[int]
    times: list[int]
    complete: bool
    stop: str


def summarise_mcap(path: Path | str) -> McapSummary:
    """Summarise a recording; a file without footer is scanned record by record (see the module docstring).

    Raises:
        UserInputError: the file is missing or not MCAP at all.

    """
    p = Path(path)
    try:
        with p.open("rb") as f:
            summary = _indexed_summary(f)
    except OSError as exc:
        raise UserInputError(f"{p}: cannot read ({exc.strerror})") from exc
    if summary is not None:
        return summary
    scan = _scan(p, on_record=None)
    return _summary(scan, p)


def recover_mcap(source: Path | str, target: Path | str, *, overwrite: bool = False) -> McapSummary:
    """Copy every readable record of ``source`` into a new indexed MCAP file ``target``.

    Returns:
        The summary of what was copied (as read from ``source``).

    Raises:
        UserInputError: unreadable source, ``target`` exists (without ``overwrite``) or is the source.

    """
    src, dst = Path(source), Path(target)
    if dst.exists() and src.exists() and dst.resolve() == src.resolve():
        raise UserInputError(f"{dst}: the output must be a new file, not the recording itself")
    if dst.exists() and not overwrite:
        raise UserInputError(f"{dst}: exists; pass --overwrite to replace it")
    if not dst.parent.is_dir():
        raise UserInputError(f"{dst.parent}: no such folder")
    try:
        out = dst.open("wb")
    except OSError as exc:
        raise UserInputError(f"{dst}: cannot write ({exc.strerror})") from exc
    try:
        with out:
            copier = _Copier(Writer(out, compression=CompressionType.ZSTD))
            scan = _scan(src, on_record=copier.add)
            copier.finish()
    except BaseException:
        dst.unlink(missing_ok=True)  # no half-written output
        raise
    return _summary(scan, src)


def _indexed_summary(f: IO[bytes]) -> McapSummary | None:
    """The summary from the file's summary section, or None when it has none (or no footer)."""
    try:
        summary = make_reader(f).get_summary()
    except READ_ERRORS:
        return None
    if summary is None or summary.statistics is None:
        return None
    stats = summary.statistics
    topics = _topics(summary.channels, summary.schemas, Counter(stats.channel_message_counts))
    total = stats.message_count
    start, end = (stats.message_start_time, stats.message_end_time) if total else (0, 0)
    return McapSummary(topics, total, start / NS_PER_S, end / NS_PER_S)


def _scan(path: Path, on_record: Any) -> _Scan:
    scan = _Scan({}, {}, Counter(), [], complete=False, stop="")
    try:
        f = path.open("rb")
    except OSError as exc:
        raise UserInputError(f"{path}: cannot read ({exc.strerror})") from exc
    with f:
        records = _records(f)
        try:
            first = next(records)
        except READ_ERRORS + (StopIteration,) as exc:
            raise UserInputError(f"{path}: not a readable MCAP file ({exc or 'empty'})") from exc
        if not isinstance(first, Header):
            raise UserInputError(f"{path}: not a readable MCAP file (no header record)")
        if on_record is not None:
            on_record(first)
        try:
            for record in records:
                if isinstance(record, Schema):
                    scan.schemas[record.id] = record
                elif isinstance(record, Channel):
                    scan.channels[record.id] = record
                elif isinstance(record, Message):
                    scan.counts[record.channel_id] += 1
                    scan.times.append(record.log_time)
                elif isinstance(record, Footer):
                    scan.complete = True
                if on_record is not None:
                    on_record(record)
        except READ_ERRORS as exc:
            scan.stop = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    return scan


def _records(f: IO[bytes]) -> Iterator[Any]:
    yield from StreamReader(f, validate_crcs=False).records


def _topics(
    channels: dict[int, Channel], schemas: dict[int, Schema], counts: Counter[int]
) -> tuple[TopicSummary, ...]:
    return tuple(
        TopicSummary(
            topic=ch.topic,
            schema=schemas[ch.schema_id].name if ch.schema_id in schemas else "(no schema)",
            encoding=ch.message_encoding,
            count=counts[ch.id],
        )
        for ch in sorted(channels.values(), key=lambda c: c.topic)
    )


def _summary(scan: _Scan, path: Path) -> McapSummary:
    total = sum(scan.counts.values())
    start, end = (min(scan.times), max(scan.times)) if scan.times else (0, 0)
    note = ""
    if not scan.complete:
        where = f"; reading stopped at a cut record ({scan.stop})" if scan.stop else ""
        note = (
            f"{path}: no footer: the recording was not closed (killed?). Recovered {total} messages "
            f"up to t = {end / NS_PER_S:.3f} s{where}; anything after the last complete chunk is lost. "
            f"'visograsp logs recover {path} OUT.mcap' writes an indexed copy."
        )
    topics = _topics(scan.channels, scan.schemas, scan.counts)
    return McapSummary(topics, total, start / NS_PER_S, end / NS_PER_S, scan.complete, note)


class _Copier:
    """Re-registers schemas and channels under new ids and copies messages, attachments and metadata."""

    def __init__(self, writer: Writer) -> None:
        self.writer = writer
        self.started = False
        self.schema_ids: dict[int, int] = {0: 0}
        self.channel_ids: dict[int, int] = {}

    def add(self, record: Any) -> None:
        w = self.writer
        if isinstance(record, Header):
            w.start(profile=record.profile, library=record.library)
            self.started = True
        elif isinstance(record, Schema) and record.id not in self.schema_ids:
            self.schema_ids[record.id] = w.register_schema(record.name, record.encoding, record.data)
        elif isinstance(record, Channel) and record.id not in self.channel_ids:
            self.channel_ids[record.id] = w.register_channel(
                record.topic,
                record.message_encoding,
                self.schema_ids.get(record.schema_id, 0),
                record.metadata,
            )
        elif isinstance(record, Message) and record.channel_id in self.channel_ids:
            w.add_message(
                self.channel_ids[record.channel_id],
                record.log_time,
                record.data,
                record.publish_time,
                record.sequence,
            )
        elif isinstance(record, Attachment):
            w.add_attachment(record.create_time, record.log_time, record.name, record.media_type, record.data)
        elif isinstance(record, Metadata):
            w.add_metadata(record.name, record.metadata)

    def finish(self) -> None:
        if not self.started:
            self.writer.start()
        self.writer.finish()

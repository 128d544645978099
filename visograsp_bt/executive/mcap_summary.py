"""Read an MCAP file's topics, message counts and time range (``mcap`` package)."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import make_reader

from visograsp_bt.errors import UserInputError

NS_PER_S = 1e9


@dataclass(frozen=True)
class TopicSummary:
    """One channel of the file."""

    topic: str
    schema: str
    encoding: str
    count: int


@dataclass(frozen=True)
class McapSummary:
    """Topics, counts and the log-time range (s) of a recording."""

    topics: tuple[TopicSummary, ...]
    message_count: int
    start_s: float
    end_s: float


def summarise_mcap(path: Path | str) -> McapSummary:
    """Summarise a recording; an unfinished file (no summary section) is scanned message by message.

    Raises:
        UserInputError: the file is missing or not MCAP.
    """
    p = Path(path)
    try:
        with p.open("rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            counts: Counter[int] = Counter()
            times: list[int] = []
            if summary is not None and summary.statistics is not None:
                counts.update(summary.statistics.channel_message_counts)
                times = [summary.statistics.message_start_time, summary.statistics.message_end_time]
                channels, schemas = summary.channels, summary.schemas
            else:
                channels, schemas = {}, {}
                for schema, channel, message in reader.iter_messages():
                    counts[channel.id] += 1
                    channels[channel.id] = channel
                    if schema is not None:
                        schemas[schema.id] = schema
                    times.append(message.log_time)
    except OSError as exc:
        raise UserInputError(f"{p}: cannot read ({exc.strerror})") from exc
    except (McapError, ValueError, EOFError) as exc:
        raise UserInputError(f"{p}: not a readable MCAP file ({exc})") from exc
    topics = tuple(
        TopicSummary(
            topic=ch.topic,
            schema=schemas[ch.schema_id].name if ch.schema_id in schemas else "(no schema)",
            encoding=ch.message_encoding,
            count=counts[ch.id],
        )
        for ch in sorted(channels.values(), key=lambda c: c.topic)
    )
    total = sum(counts.values())
    start, end = (min(times), max(times)) if times and total else (0, 0)
    return McapSummary(topics, total, start / NS_PER_S, end / NS_PER_S)

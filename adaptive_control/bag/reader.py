"""Read rosbag2 MCAP bags, tolerating truncated and corrupted files.

A bag is read record by record from the front of each ``.mcap`` file (the summary at the end
is not needed, so a bag whose recorder was killed reads the same way as a finished one). The
framing -- 1-byte opcode, 8-byte length -- is checked against the file size before a record is
parsed; the records themselves are parsed by the ``mcap`` library's record classes, chunks
split with ``mcap.stream_reader.breakup_chunk`` (CRC checked), and messages decoded with
``mcap_ros2`` (or rclpy, ``backend='rclpy'``). Whatever cannot be read becomes a
:class:`BagProblem` naming the file and the byte offset of the record:

- a file that ends inside a record, or without a footer, is *truncated*: everything before
  the offending record is returned;
- a chunk whose CRC does not match is *corrupt*: it is skipped, reading goes on after it;
- an unreadable record header (unknown opcode) stops reading that file;
- a topic whose schema cannot be decoded (unknown type, ``ros2idl``, bad definition) is
  reported once; its messages are still counted and returned raw.
"""
from __future__ import annotations

import importlib
import io
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import (Attachment, AttachmentIndex, Channel, Chunk, ChunkIndex, DataEnd,
                          Footer, Header, Message, MessageIndex, Metadata, MetadataIndex, Schema,
                          Statistics, SummaryOffset)
from mcap.stream_reader import CRCValidationError, breakup_chunk

from . import qos as qos_mod
from .metadata import BagMetadata, read_metadata
from .writer import BagError
from .definitions import split_type

MAGIC = bytes((137, 77, 67, 65, 80, 48, 13, 10))
_PARSERS = {
    Opcode.HEADER: Header.read, Opcode.FOOTER: Footer.read, Opcode.SCHEMA: Schema.read,
    Opcode.CHANNEL: Channel.read, Opcode.CHUNK: Chunk.read,
    Opcode.MESSAGE_INDEX: MessageIndex.read, Opcode.CHUNK_INDEX: ChunkIndex.read,
    Opcode.ATTACHMENT: Attachment.read, Opcode.ATTACHMENT_INDEX: AttachmentIndex.read,
    Opcode.STATISTICS: Statistics.read, Opcode.METADATA: Metadata.read,
    Opcode.METADATA_INDEX: MetadataIndex.read, Opcode.SUMMARY_OFFSET: SummaryOffset.read,
    Opcode.DATA_END: DataEnd.read,
}


def _opcode_name(opcode: int) -> str:
    try:
        return Opcode(opcode).name
    except ValueError:
        return f'opcode 0x{opcode:02x}'


@dataclass(frozen=True)
class BagProblem:
    """Something in a bag that could not be read: file, byte offset, what and why."""

    file: str
    offset: int
    reason: str
    kind: str = 'corrupt'   # truncated | corrupt | undecodable | metadata

    def __str__(self) -> str:
        return f'{self.file}: offset {self.offset}: {self.reason}'


@dataclass
class BagMessage:
    """One message as stored: raw CDR bytes with its times (ns since the epoch)."""

    topic: str
    type: str
    log_time: int
    publish_time: int
    sequence: int
    data: bytes
    file: str
    offset: int


@dataclass
class TopicInfo:
    """A topic of a bag: its channel metadata plus what a scan counted."""

    name: str
    type: str
    serialization_format: str
    offered_qos_profiles: list[dict]
    type_description_hash: str
    schema_encoding: str
    schema_text: str
    message_count: int = 0
    first_ns: int | None = None
    last_ns: int | None = None


@dataclass
class BagSummary:
    """Result of :meth:`BagReader.scan`."""

    files: list[Path]
    topics: dict[str, TopicInfo]
    message_count: int
    start_ns: int
    end_ns: int
    file_counts: dict[str, tuple[int, int, int]]   # name -> (count, first_ns, last_ns)
    problems: list[BagProblem]
    finished: dict[str, bool]                        # name -> footer present
    ros_distro: str = ''
    profile: str = ''
    statistics: dict[str, Statistics] = field(default_factory=dict)

    @property
    def duration_ns(self) -> int:
        return self.end_ns - self.start_ns if self.message_count else 0

    @property
    def ok(self) -> bool:
        """No problem at all (every file finished, nothing corrupt or undecodable)."""
        return not self.problems

    def counts(self) -> dict[str, int]:
        return {name: t.message_count for name, t in self.topics.items()}


class BagReader:
    """Reader of a bag directory (or of one ``.mcap`` file).

    Parameters
    ----------
    path : path
        A rosbag2 bag directory (``metadata.yaml`` + ``*.mcap``) or a ``.mcap`` file. A
        missing or unreadable ``metadata.yaml`` is no obstacle: the files are found by name.

    Raises
    ------
    BagError
        Nothing at ``path``, or no ``.mcap`` file in it.
    """

    def __init__(self, path):
        path = Path(path)
        self.problems: list[BagProblem] = []
        self._defs: dict[tuple[str, str], tuple[Schema | None, Channel]] = {}
        self.metadata: BagMetadata | None = None
        self.metadata_error: str | None = None
        if path.is_dir():
            self.bag_dir = path
            self._load_metadata()
            files = []
            if self.metadata is not None:
                files = [path / f for f in self.metadata.relative_file_paths
                         if (path / f).is_file()]
            if not files:
                files = sorted(path.glob('*.mcap'))
        elif path.is_file():
            self.bag_dir = path.parent
            files = [path]
            self._load_metadata()
            if self.metadata is not None and path.name not in self.metadata.relative_file_paths:
                self.metadata = None
        else:
            raise BagError(f'no bag at {path}: no such file or directory')
        if not files:
            raise BagError(f'{path}: no .mcap file in the bag directory')
        self.path = path
        self.files: list[Path] = files

    def _load_metadata(self) -> None:
        try:
            self.metadata = read_metadata(self.bag_dir)
        except (ValueError, OSError) as exc:
            self.metadata = None
            self.metadata_error = str(exc)

    # --- records ----------------------------------------------------------------------------
    def _problem(self, file: Path, offset: int, reason: str, kind: str = 'corrupt') -> None:
        self.problems.append(BagProblem(str(file), offset, reason, kind))

    def _records(self, file: Path) -> Iterator[tuple[int, object]]:
        """``(offset, record)`` of one file, chunks broken up; problems recorded, never raised."""
        try:
            size = os.path.getsize(file)
            f = open(file, 'rb')
        except OSError as exc:
            self._problem(file, 0, f'cannot open: {exc.strerror or exc}', 'corrupt')
            return
        with f:
            if f.read(8) != MAGIC:
                self._problem(file, 0, 'not an MCAP file (bad magic bytes)', 'corrupt')
                return
            offset = 8
            while True:
                head = f.read(9)
                if not head:
                    self._problem(file, offset, 'file ends without summary and footer: the '
                                  'recording did not finish (truncated)', 'truncated')
                    return
                if len(head) < 9:
                    self._problem(file, offset, f'truncated record header ({len(head)} of 9 '
                                  'bytes)', 'truncated')
                    return
                opcode, length = struct.unpack('<BQ', head)
                name = _opcode_name(opcode)
                parser = _PARSERS.get(opcode)
                if parser is None and opcode < 0x80:
                    self._problem(file, offset, f'unreadable record header ({name}, length '
                                  f'{length}): corrupt file, reading stops here', 'corrupt')
                    return
                if offset + 9 + length > size:
                    self._problem(file, offset, f'truncated {name} record: {length} bytes '
                                  f'declared, {size - offset - 9} in the file', 'truncated')
                    return
                body = f.read(length)
                offset_here, offset = offset, offset + 9 + length
                if parser is None:
                    continue   # a private record (opcode >= 0x80): skip, as the spec says
                try:
                    if opcode == Opcode.MESSAGE:
                        record = Message.read(ReadDataStream(io.BytesIO(body)), length)
                    else:
                        record = parser(ReadDataStream(io.BytesIO(body)))
                except (McapError, struct.error, UnicodeDecodeError, ValueError) as exc:
                    self._problem(file, offset_here, f'corrupt {name} record: '
                                  f'{type(exc).__name__}: {exc}', 'corrupt')
                    continue
                if isinstance(record, Chunk):
                    try:
                        inner = breakup_chunk(record, validate_crc=True)
                    except CRCValidationError:
                        self._problem(file, offset_here, 'corrupt chunk (CRC mismatch), '
                                      'skipped', 'corrupt')
                        continue
                    except (McapError, struct.error, UnicodeDecodeError, ValueError) as exc:
                        self._problem(file, offset_here, f'corrupt chunk ({type(exc).__name__}:'
                                      f' {exc}), skipped', 'corrupt')
                        continue
                    for r in inner:
                        yield offset_here, r
                    continue
                yield offset_here, record
                if isinstance(record, Footer):
                    if f.read(8) != MAGIC:
                        self._problem(file, offset, 'footer not followed by the MCAP magic',
                                      'truncated')
                    return

    def _iter(self, topics: Iterable[str] | None, summary: dict | None
              ) -> Iterator[BagMessage]:
        wanted = set(topics) if topics is not None else None
        for file in self.files:
            schemas: dict[int, Schema] = {}
            channels: dict[int, Channel] = {}
            unknown_channels: set[int] = set()
            for offset, record in self._records(file):
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                    self._defs[(str(file), record.topic)] = (schemas.get(record.schema_id),
                                                             record)
                    if summary is not None:
                        self._note_channel(record, schemas.get(record.schema_id), summary)
                elif isinstance(record, Message):
                    channel = channels.get(record.channel_id)
                    if channel is None:
                        if record.channel_id not in unknown_channels:
                            unknown_channels.add(record.channel_id)
                            self._problem(file, offset, f'message of unknown channel '
                                          f'{record.channel_id} (its Channel record is '
                                          'missing), skipped')
                        continue
                    if wanted is not None and channel.topic not in wanted:
                        continue
                    schema = schemas.get(channel.schema_id)
                    yield BagMessage(channel.topic, schema.name if schema else '',
                                     record.log_time, record.publish_time, record.sequence,
                                     record.data, str(file), offset)
                elif summary is not None:
                    if isinstance(record, Header):
                        summary['profile'] = record.profile
                    elif isinstance(record, Metadata) and record.name == 'rosbag2':
                        summary['ros_distro'] = record.metadata.get('ROS_DISTRO', '')
                    elif isinstance(record, Statistics):
                        summary['statistics'][file.name] = record
                    elif isinstance(record, Footer):
                        summary['finished'][file.name] = True

    @staticmethod
    def _note_channel(channel: Channel, schema: Schema | None, summary: dict) -> None:
        topics = summary['topics']
        if channel.topic in topics:
            return
        try:
            profiles = qos_mod.load(channel.metadata.get('offered_qos_profiles', ''))
        except (ValueError, Exception):   # a bad QoS string must not stop the scan
            profiles = []
        topics[channel.topic] = TopicInfo(
            name=channel.topic, type=schema.name if schema else '',
            serialization_format=channel.message_encoding, offered_qos_profiles=profiles,
            type_description_hash=channel.metadata.get('topic_type_hash', ''),
            schema_encoding=schema.encoding if schema else '',
            schema_text=schema.data.decode(errors='replace') if schema else '')

    # --- public API ---------------------------------------------------------------------------
    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """Messages in file order (receive order), raw; problems go to :attr:`problems`."""
        self.problems = []
        return self._iter(topics, None)

    def scan(self) -> BagSummary:
        """One pass over every file: topics, counts, times, problems."""
        self.problems = []
        acc = {'topics': {}, 'statistics': {}, 'finished': {f.name: False for f in self.files},
               'ros_distro': '', 'profile': ''}
        file_counts: dict[str, list] = {}
        start = end = None
        total = 0
        for m in self._iter(None, acc):
            t = acc['topics'][m.topic]
            t.message_count += 1
            t.first_ns = m.log_time if t.first_ns is None else min(t.first_ns, m.log_time)
            t.last_ns = m.log_time if t.last_ns is None else max(t.last_ns, m.log_time)
            fc = file_counts.setdefault(Path(m.file).name, [0, m.log_time, m.log_time])
            fc[0] += 1
            fc[1] = min(fc[1], m.log_time)
            fc[2] = max(fc[2], m.log_time)
            start = m.log_time if start is None else min(start, m.log_time)
            end = m.log_time if end is None else max(end, m.log_time)
            total += 1
        for name, stats in acc['statistics'].items():
            counted = file_counts.get(name, [0])[0]
            if stats.message_count != counted:
                self._problem(self.bag_dir / name, 0, f'summary statistics say '
                              f'{stats.message_count} messages, {counted} are readable')
        for info in acc['topics'].values():
            if info.schema_encoding != 'ros2msg' or info.serialization_format != 'cdr':
                self._problem(self.bag_dir, 0, f'topic {info.name}: type {info.type or "?"} '
                              f'has no decodable definition (schema encoding '
                              f'{info.schema_encoding!r}, message encoding '
                              f'{info.serialization_format!r})', 'undecodable')
        return BagSummary(
            files=list(self.files), topics=acc['topics'], message_count=total,
            start_ns=start or 0, end_ns=end or 0,
            file_counts={k: tuple(v) for k, v in file_counts.items()},
            problems=list(self.problems), finished=acc['finished'],
            ros_distro=acc['ros_distro'], profile=acc['profile'],
            statistics=acc['statistics'])

    def decoded_messages(self, topics: Iterable[str] | None = None, backend: str = 'mcap_ros2'
                         ) -> Iterator[tuple[BagMessage, object]]:
        """``(message, decoded)`` pairs; a topic that cannot be decoded is reported, skipped.

        ``backend='mcap_ros2'`` decodes with the definition stored in the bag (no ROS
        packages needed; objects with the message's fields as attributes);
        ``backend='rclpy'`` deserializes into the installed Python message classes.
        """
        self.problems = []
        decoders: dict[tuple, object] = {}
        failed: set[str] = set()
        schemas_by_topic: dict[str, tuple] = {}
        for m in self._iter(topics, None):
            if m.topic in failed:
                continue
            key = (m.file, m.topic)
            decoder = decoders.get(key)
            if decoder is None:
                try:
                    decoder = self._decoder(m, backend, schemas_by_topic)
                except Exception as exc:   # any failure to build a decoder is a report
                    failed.add(m.topic)
                    self._problem(m.file, m.offset, f'topic {m.topic}: cannot decode type '
                                  f'{m.type or "?"}: {exc}', 'undecodable')
                    continue
                decoders[key] = decoder
            try:
                yield m, decoder(m.data)
            except Exception as exc:   # a message that does not match its schema
                self._problem(m.file, m.offset, f'topic {m.topic}: message does not decode as '
                              f'{m.type}: {type(exc).__name__}: {exc}', 'corrupt')

    def _decoder(self, m: BagMessage, backend: str, cache: dict):
        if backend == 'rclpy':
            from rclpy.serialization import deserialize_message
            cls = message_class(m.type)
            return lambda data: deserialize_message(data, cls)
        if backend != 'mcap_ros2':
            raise ValueError(f'unknown backend {backend!r} (mcap_ros2 or rclpy)')
        from mcap_ros2.decoder import DecoderFactory
        schema, channel = self._defs[(m.file, m.topic)]
        decoder = DecoderFactory().decoder_for(channel.message_encoding, schema)
        if decoder is None:
            raise ValueError(f'no ros2msg/cdr definition in the bag (schema encoding '
                             f'{schema.encoding if schema else None!r})')
        return decoder


def message_class(type_name: str):
    """Return the installed Python class of ``pkg/msg/Type`` (else ImportError/AttributeError)."""
    pkg, ns, name = split_type(type_name)
    module = importlib.import_module(f'{pkg}.{ns}')
    return getattr(module, name)


def check_metadata(summary: BagSummary, metadata: BagMetadata | None) -> list[str]:
    """Differences between ``metadata.yaml`` and what the files hold (empty: consistent)."""
    if metadata is None:
        return ['metadata.yaml is missing']
    out = []
    if metadata.message_count != summary.message_count:
        out.append(f'message_count {metadata.message_count} in metadata.yaml, '
                   f'{summary.message_count} in the files')
    meta_counts = metadata.topic_counts()
    for name, count in summary.counts().items():
        if meta_counts.get(name) != count:
            out.append(f'topic {name}: {meta_counts.get(name)} messages in metadata.yaml, '
                       f'{count} in the files')
    for name in set(meta_counts) - set(summary.topics):
        out.append(f'topic {name} is in metadata.yaml but not in the files')
    if summary.message_count:
        if metadata.starting_time_ns != summary.start_ns:
            out.append(f'starting_time {metadata.starting_time_ns} in metadata.yaml, '
                       f'{summary.start_ns} in the files')
        if metadata.duration_ns != summary.duration_ns:
            out.append(f'duration {metadata.duration_ns} in metadata.yaml, '
                       f'{summary.duration_ns} in the files')
    files = sorted(f.name for f in summary.files)
    if sorted(metadata.relative_file_paths) != files:
        out.append(f'files {metadata.relative_file_paths} in metadata.yaml, {files} on disk')
    return out


__all__ = ['BagMessage', 'BagProblem', 'BagReader', 'BagSummary', 'TopicInfo',
           'check_metadata', 'message_class']

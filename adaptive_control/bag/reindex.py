"""Rebuild a bag's ``metadata.yaml`` from what its ``.mcap`` files actually hold; repair files.

The ``ros2 bag reindex`` of this package: after a recorder crash (no ``metadata.yaml``) or when
the file is stale (counts that do not match the data), scan every ``.mcap`` file of the bag with
the tolerant :class:`~adaptive_control.bag.reader.BagReader` and write a fresh version 9
``metadata.yaml`` describing every readable message. The ``.mcap`` files are not modified.

``repair=True`` (``bag reindex --repair``) also rewrites each damaged file (truncated: no
summary and footer, or corrupt chunks) as a finished MCAP file holding every readable record,
with the ``mcap`` library's Writer -- what strict readers (the mcap TypeScript library's
indexed reader, ``rosbags``) need, like the ``mcap recover`` tool does. The original is kept
next to it as ``<name>.mcap.damaged``; nothing is deleted.
"""
from __future__ import annotations

import os
from pathlib import Path

from . import robot as robot_mod
from .metadata import BagMetadata, FileInfo, TopicMetadata, write_metadata
from .reader import BagReader, BagSummary
from .writer import BagError


def metadata_from_summary(summary: BagSummary, custom_data: dict | None = None,
                          ros_distro: str = '') -> BagMetadata:
    """Return a :class:`BagMetadata` describing exactly what ``summary`` counted."""
    topics = [TopicMetadata(name=t.name, type=t.type, serialization_format=t.serialization_format,
                            offered_qos_profiles=t.offered_qos_profiles,
                            type_description_hash=t.type_description_hash,
                            message_count=t.message_count)
              for t in summary.topics.values()]
    files = []
    for path in summary.files:
        count, first, last = summary.file_counts.get(path.name, (0, 0, 0))
        files.append(FileInfo(path=path.name, starting_time_ns=first if count else 0,
                              duration_ns=(last - first) if count else 0, message_count=count))
    return BagMetadata(topics=topics, files=files, starting_time_ns=summary.start_ns,
                       duration_ns=summary.duration_ns, message_count=summary.message_count,
                       custom_data=dict(custom_data or {}),
                       ros_distro=summary.ros_distro or ros_distro or 'jazzy')


DAMAGED_SUFFIX = '.damaged'


def repair_mcap(src, dst) -> int:
    """Write ``dst``: a finished MCAP file with every readable record of ``src``; messages.

    Schemas, channels (with their metadata), messages (times, sequence, bytes unchanged) and
    Metadata records are copied in file order; ids are renumbered by the Writer.
    """
    from mcap.records import Channel, Header, Message, Metadata, Schema
    from mcap.writer import CompressionType, Writer

    reader = BagReader(src)
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    count = 0
    with open(dst, 'xb') as out:
        writer = Writer(out, compression=CompressionType.NONE, enable_crcs=True)
        started = False
        for _, record in reader._records(Path(src)):
            if isinstance(record, Header):
                writer.start(profile=record.profile, library=record.library)
                started = True
                continue
            if not started:
                writer.start(profile='ros2')
                started = True
            if isinstance(record, Schema) and record.id not in schema_ids:
                schema_ids[record.id] = writer.register_schema(record.name, record.encoding,
                                                               record.data)
            elif isinstance(record, Channel) and record.id not in channel_ids:
                channel_ids[record.id] = writer.register_channel(
                    record.topic, record.message_encoding, schema_ids.get(record.schema_id, 0),
                    dict(record.metadata))
            elif isinstance(record, Message) and record.channel_id in channel_ids:
                writer.add_message(channel_ids[record.channel_id], record.log_time, record.data,
                                   record.publish_time, record.sequence)
                count += 1
            elif isinstance(record, Metadata):
                writer.add_metadata(record.name, dict(record.metadata))
        if not started:
            writer.start(profile='ros2')
        writer.finish()
        out.flush()
        os.fsync(out.fileno())
    return count


def _repair_files(bag_dir: Path, summary: BagSummary) -> list[Path]:
    damaged = {Path(p.file).name for p in summary.problems if p.kind in ('truncated', 'corrupt')}
    repaired = []
    for path in summary.files:
        if path.name not in damaged:
            continue
        keep = path.with_name(path.name + DAMAGED_SUFFIX)
        if keep.exists():
            raise BagError(f'{keep} exists: a previous repair kept the damaged original there; '
                           'move it away first')
        tmp = path.with_name(path.name + '.repairing')
        tmp.unlink(missing_ok=True)
        try:
            repair_mcap(path, tmp)
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            raise BagError(f'cannot write the repaired {path}: {exc.strerror or exc}') from exc
        os.replace(path, keep)
        os.replace(tmp, path)
        repaired.append(path)
    return repaired


def reindex(bag_dir, repair: bool = False) -> tuple[BagMetadata, BagSummary]:
    """Scan ``bag_dir`` and (re)write its ``metadata.yaml``; return it and the scan.

    ``custom_data`` of a readable old ``metadata.yaml`` is kept, with ``reindexed: true`` added;
    if it does not name the robot and the bag holds a ``/robot_description`` message, the
    robot entries of :func:`adaptive_control.bag.robot.custom_data` are added from it (the
    recorder writes them at close, so a crashed recording gets them back here).
    ``repair``: first rewrite damaged files (see the module docstring); the returned scan is
    the one of the damaged originals (what was wrong), the metadata that of the repaired files.

    Raises
    ------
    BagError
        ``bag_dir`` is not a directory holding ``.mcap`` files, or metadata.yaml cannot be
        written.
    """
    bag_dir = Path(bag_dir)
    if not bag_dir.is_dir():
        raise BagError(f'{bag_dir} is not a bag directory')
    reader = BagReader(bag_dir)
    summary = reader.scan()
    custom = dict(reader.metadata.custom_data) if reader.metadata is not None else {}
    custom['reindexed'] = 'true'
    if robot_mod.SHA_KEY not in custom and robot_mod.TOPIC in summary.topics:
        texts = robot_mod.texts_of(
            msg for _, msg in BagReader(bag_dir).decoded_messages([robot_mod.TOPIC]))
        if texts:
            custom.update(robot_mod.custom_data(texts[0]))
    described = summary
    if repair:
        repaired = _repair_files(bag_dir, summary)
        if repaired:
            custom['repaired'] = ','.join(p.name for p in repaired)
            described = BagReader(bag_dir).scan()
    meta = metadata_from_summary(described, custom,
                                 reader.metadata.ros_distro if reader.metadata else '')
    try:
        write_metadata(bag_dir, meta)
    except OSError as exc:
        raise BagError(f'cannot write {bag_dir}/metadata.yaml: {exc.strerror or exc}') from exc
    return meta, summary


__all__ = ['DAMAGED_SUFFIX', 'metadata_from_summary', 'reindex', 'repair_mcap']

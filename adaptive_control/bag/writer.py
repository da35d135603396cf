"""rosbag2-compatible MCAP bag writer (ROS-free: takes serialized CDR bytes).

A bag is a directory ``<bag>/`` holding ``<bag>_0.mcap`` and ``metadata.yaml``, as
``ros2 bag record -s mcap`` writes it (rosbag2 ``rosbag2_storage_mcap``, Jazzy):

- MCAP profile ``ros2``; one Schema per type with encoding ``ros2msg`` and the complete
  concatenated definition (:mod:`adaptive_control.bag.definitions`); one Channel per topic with
  message encoding ``cdr`` and channel metadata ``offered_qos_profiles`` (the YAML rosbag2
  writes, :mod:`adaptive_control.bag.qos`) and ``topic_type_hash`` (``RIHS01_...``); a Metadata
  record ``rosbag2`` with ``ROS_DISTRO``. Message ``log_time`` is the receive time and
  ``publish_time`` the send time when known (else the receive time), in ns since the epoch.
- **Crash safety.** Messages go into chunks that are closed and written out when they are
  ``chunk_duration`` old (<= 1 s, default 0.5 s) or ``chunk_size`` bytes big, whichever comes
  first; :meth:`BagWriter.maybe_flush` lets the owner close a chunk on a timer even when no
  message arrives. Every complete chunk is followed by its message indexes, and the file is
  written with unbuffered complete ``write(2)`` calls, so a SIGKILL loses at most the open
  chunk: what is on disk is a valid MCAP data section missing only its summary and footer,
  which :mod:`adaptive_control.bag.reader` reads and :mod:`adaptive_control.bag.reindex`
  turns into a fresh ``metadata.yaml``.
- **Write errors** (disk full, file size limit, I/O error): the file is cut back to the end of
  the last complete chunk, so it stays readable, and :class:`BagWriteError` says so; the
  counts of what was kept go to ``metadata.yaml`` at :meth:`BagWriter.close`. A full disk
  still has room for it: ``metadata.yaml.reserve`` (64 KiB of zeros, written when the bag is
  created) is removed right before ``metadata.yaml`` is written.
"""
from __future__ import annotations

import errno
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

from mcap.well_known import MessageEncoding
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from . import qos as qos_mod
from .definitions import MessageDefinition, message_definition, normalize_type, type_hash
from .metadata import (BagMetadata, FileInfo, TopicMetadata, metadata_path, write_metadata)
from .. import __version__

#: upper bound of ``chunk_duration`` (s): what a SIGKILL may lose
MAX_CHUNK_DURATION = 1.0
_COMPRESSION = {'none': CompressionType.NONE, 'lz4': CompressionType.LZ4,
                'zstd': CompressionType.ZSTD}


class BagError(Exception):
    """A bag cannot be created, written or read; the message names the path."""


class BagExistsError(BagError, FileExistsError):
    """The output bag directory exists and overwriting was not requested."""


class BagWriteError(BagError):
    """Writing failed (e.g. disk full); the bag keeps everything up to the last chunk."""

    def __init__(self, message: str, errno_: int | None = None):
        super().__init__(message)
        self.errno = errno_


class _Sink:
    """Unbuffered file with complete writes and a position the bag can be cut back to."""

    def __init__(self, path: Path):
        self.path = path
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, 'O_CLOEXEC', 0),
                          0o644)
        self.pos = 0

    def write(self, data) -> int:
        view = memoryview(data)
        total = len(view)
        while view:
            n = os.write(self.fd, view)
            if n <= 0:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            self.pos += n
            view = view[n:]
        return total

    def tell(self) -> int:
        return self.pos

    def flush(self) -> None:
        pass

    def cut(self, pos: int) -> None:
        os.ftruncate(self.fd, pos)
        os.lseek(self.fd, pos, os.SEEK_SET)
        self.pos = pos

    def sync(self) -> None:
        os.fsync(self.fd)

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


@dataclass
class _Counts:
    messages: int = 0
    first_ns: int | None = None
    last_ns: int | None = None

    def add(self, t: int, n: int = 1) -> None:
        self.messages += n
        self.first_ns = t if self.first_ns is None else min(self.first_ns, t)
        self.last_ns = t if self.last_ns is None else max(self.last_ns, t)

    def merge(self, other: '_Counts') -> None:
        if other.messages:
            self.add(other.first_ns, 0)
            self.add(other.last_ns, 0)
            self.messages += other.messages


def _is_bag_content(path: Path) -> bool:
    return path.is_file() and (path.suffix == '.mcap' or path.name.endswith('.mcap.damaged')
                               or path.name.startswith('metadata.yaml'))


#: a file of zeros in the bag directory while it is written, removed right before
#: ``metadata.yaml`` is written: a recording that filled the disk still has room for it (the
#: ``.mcap`` is cut back to its last complete chunk, which may free less than one block)
RESERVE_NAME = 'metadata.yaml.reserve'
RESERVE_BYTES = 64 * 1024


def _reserve_space(path: Path, size: int) -> Path | None:
    """Write ``size`` zero bytes to ``path``; return it, or None if there is no room."""
    try:
        with open(path, 'wb') as f:
            f.write(bytes(size))
            f.flush()
            os.fsync(f.fileno())
    except OSError:
        path.unlink(missing_ok=True)
        return None
    return path


def prepare_bag_dir(path, overwrite: bool = False) -> Path:
    """Create the (empty) bag directory ``path``, parents included.

    Raises
    ------
    BagExistsError
        ``path`` exists and ``overwrite`` is false (or it is not a bag directory: overwriting
        only ever deletes ``*.mcap`` and ``metadata.yaml`` files).
    BagError
        ``path`` cannot be created (read-only file system, a parent is a file, no permission).
    """
    path = Path(path)
    if path.exists() or path.is_symlink():
        if not overwrite:
            raise BagExistsError(f'bag directory {path} already exists (choose another output '
                                 'or set overwrite)')
        if not path.is_dir():
            raise BagExistsError(f'{path} exists and is not a directory; not overwriting it')
        foreign = [p.name for p in path.iterdir() if not _is_bag_content(p)]
        if foreign:
            raise BagExistsError(f'{path} is not a bag directory (it holds {foreign[:3]}); '
                                 'not overwriting it')
        shutil.rmtree(path)
    try:
        path.mkdir(parents=True)
    except OSError as exc:
        raise BagError(f'cannot create bag directory {path}: {exc.strerror or exc}') from exc
    if not os.access(path, os.W_OK | os.X_OK):
        raise BagError(f'cannot write to bag directory {path}: permission denied')
    return path


class BagWriter:
    """Write serialized messages into a new rosbag2 MCAP bag directory.

    Parameters
    ----------
    path : path
        The bag directory to create (must not exist unless ``overwrite``).
    overwrite : bool
        Replace an existing bag directory.
    chunk_duration : float
        Close the open chunk once it is this old (s), ``0 < chunk_duration <= 1``.
    chunk_size : int
        Close the open chunk once it holds this many bytes.
    compression : {'none', 'lz4', 'zstd'}
        Chunk compression (rosbag2's default is none).
    ros_distro : str, optional
        Stored in the bag (default ``$ROS_DISTRO`` or ``jazzy``).

    Raises
    ------
    BagExistsError, BagError, ValueError
        See :func:`prepare_bag_dir`; bad options.
    """

    def __init__(self, path, *, overwrite: bool = False, chunk_duration: float = 0.5,
                 chunk_size: int = 4 * 1024 * 1024, compression: str = 'none',
                 ros_distro: str | None = None):
        if not 0.0 < float(chunk_duration) <= MAX_CHUNK_DURATION:
            raise ValueError(f"parameter 'chunk_duration': must be in (0, {MAX_CHUNK_DURATION}] "
                             f's, got {chunk_duration}')
        if int(chunk_size) < 1024:
            raise ValueError(f"parameter 'chunk_size': must be >= 1024 bytes, got {chunk_size}")
        if compression not in _COMPRESSION:
            raise ValueError(f"parameter 'compression': one of {sorted(_COMPRESSION)}, "
                             f'got {compression!r}')
        if compression != 'none':
            module = {'lz4': 'lz4.frame', 'zstd': 'zstandard'}[compression]
            try:
                __import__(module)
            except ImportError:
                raise ValueError(f"parameter 'compression': {compression} needs the Python "
                                 f'package {module.split(".")[0]}, which is not '
                                 'installed') from None
        self.bag_dir = prepare_bag_dir(path, overwrite)
        self.mcap_path = self.bag_dir / f'{self.bag_dir.name}_0.mcap'
        self._reserve = _reserve_space(self.bag_dir / RESERVE_NAME, RESERVE_BYTES)
        self.chunk_duration = float(chunk_duration)
        self.ros_distro = ros_distro or os.environ.get('ROS_DISTRO') or 'jazzy'
        self.compression = compression
        try:
            self._sink = _Sink(self.mcap_path)
        except OSError as exc:
            raise BagError(f'cannot create {self.mcap_path}: {exc.strerror or exc}') from exc
        self._mcap = Writer(self._sink, chunk_size=int(chunk_size),
                            compression=_COMPRESSION[compression], enable_crcs=True)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._topics: dict[str, TopicMetadata] = {}
        self._committed: dict[str, _Counts] = {}
        self._pending: dict[str, _Counts] = {}
        self._pending_since: float | None = None
        self._committed_pos = 0
        self._closed = False
        self.failure: BagWriteError | None = None
        try:
            self._mcap.start(profile='ros2',
                             library=f'adaptive_control/{__version__} {LIBRARY_IDENTIFIER}')
            self._mcap.add_metadata('rosbag2', {'ROS_DISTRO': self.ros_distro})
        except OSError as exc:
            self._sink.close()
            raise BagError(f'cannot write {self.mcap_path}: {exc.strerror or exc}') from exc
        self._committed_pos = self._sink.tell()

    # --- topics -----------------------------------------------------------------------------
    def has_topic(self, name: str) -> bool:
        return name in self._channels

    @property
    def topics(self) -> dict[str, TopicMetadata]:
        """Return the registered topics, as metadata without counts."""
        return dict(self._topics)

    def add_topic(self, name: str, type_name: str, offered_qos_profiles: Iterable[dict] = (),
                  type_description_hash: str | None = None,
                  definition: MessageDefinition | None = None,
                  serialization_format: str = MessageEncoding.CDR) -> TopicMetadata:
        """Register topic ``name`` of ``type_name`` (``pkg/msg/Type``); idempotent.

        ``definition`` and ``type_description_hash`` default to the locally installed ones
        (:func:`~adaptive_control.bag.definitions.message_definition`, ``type_hash``); a type
        without a local definition gets schema encoding ``unknown``, as in rosbag2.
        """
        if name in self._topics:
            return self._topics[name]
        self._check_writable()
        try:
            type_name = normalize_type(type_name)
        except ValueError:
            pass
        definition = definition or message_definition(type_name)
        if type_description_hash is None:
            type_description_hash = type_hash(type_name)
        profiles = [qos_mod.normalize(p) for p in offered_qos_profiles]
        meta = TopicMetadata(name=name, type=type_name, serialization_format=serialization_format,
                             offered_qos_profiles=profiles,
                             type_description_hash=type_description_hash or '')
        try:
            schema_id = self._schemas.get(type_name)
            if schema_id is None:
                schema_id = self._mcap.register_schema(type_name, definition.encoding,
                                                       definition.data)
                self._schemas[type_name] = schema_id
            channel_id = self._mcap.register_channel(
                topic=name, message_encoding=serialization_format, schema_id=schema_id,
                metadata={'offered_qos_profiles': qos_mod.dump(profiles),
                          'topic_type_hash': meta.type_description_hash})
        except OSError as exc:
            self._fail(exc)
        self._channels[name] = channel_id
        self._topics[name] = meta
        self._committed[name] = _Counts()
        return meta

    # --- messages ---------------------------------------------------------------------------
    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None,
              sequence: int = 0) -> None:
        """Append one serialized message of a registered topic.

        Raises
        ------
        KeyError
            ``topic`` was not registered with :meth:`add_topic`.
        BagWriteError
            The file could not be written (see the module docstring).
        """
        self._check_writable()
        channel_id = self._channels[topic]
        log_time_ns = int(log_time_ns)
        pos = self._sink.tell()
        try:
            self._mcap.add_message(
                channel_id=channel_id, log_time=log_time_ns, data=data,
                publish_time=log_time_ns if publish_time_ns is None else int(publish_time_ns),
                sequence=int(sequence) & 0xFFFFFFFF)
        except OSError as exc:
            self._fail(exc)
        counts = self._pending.get(topic)
        if counts is None:
            counts = self._pending[topic] = _Counts()
        counts.add(log_time_ns)
        if self._sink.tell() != pos:
            self._commit()  # the chunk reached chunk_size and was written, this message in it
        elif self._pending_since is None:
            self._pending_since = time.monotonic()
        else:
            self.maybe_flush()

    def maybe_flush(self, now: float | None = None) -> bool:
        """Close the open chunk if it is ``chunk_duration`` old; True if one was written."""
        if self._pending_since is None or self._closed or self.failure is not None:
            return False
        now = time.monotonic() if now is None else now
        if now - self._pending_since >= self.chunk_duration:
            self.flush()
            return True
        return False

    def flush(self) -> None:
        """Write the open chunk (and its message indexes) to the file now."""
        self._check_writable()
        if self._pending_since is None and not self._pending:
            return
        try:
            self._mcap.flush()
        except OSError as exc:
            self._fail(exc)
        self._commit()

    def _commit(self) -> None:
        for topic, counts in self._pending.items():
            self._committed[topic].merge(counts)
        self._pending = {}
        self._pending_since = None
        self._committed_pos = self._sink.tell()

    # --- state ------------------------------------------------------------------------------
    @property
    def committed_bytes(self) -> int:
        """Bytes of the file that hold complete records (survive a crash)."""
        return self._committed_pos

    @property
    def message_count(self) -> int:
        """Messages accepted so far (written or in the open chunk)."""
        return (sum(c.messages for c in self._committed.values())
                + sum(c.messages for c in self._pending.values()))

    def counts(self) -> dict[str, int]:
        """Messages accepted so far per topic."""
        out = {t: c.messages for t, c in self._committed.items()}
        for t, c in self._pending.items():
            out[t] = out.get(t, 0) + c.messages
        return out

    def metadata(self, custom_data: dict | None = None) -> BagMetadata:
        """``metadata.yaml`` content for what is committed to the file."""
        total = _Counts()
        topics = []
        for name, meta in self._topics.items():
            counts = self._committed[name]
            total.merge(counts)
            topics.append(TopicMetadata(**{**meta.__dict__, 'message_count': counts.messages}))
        start = total.first_ns or 0
        duration = (total.last_ns - total.first_ns) if total.messages else 0
        return BagMetadata(
            topics=topics,
            files=[FileInfo(path=self.mcap_path.name, starting_time_ns=start,
                            duration_ns=duration, message_count=total.messages)],
            starting_time_ns=start, duration_ns=duration, message_count=total.messages,
            custom_data=dict(custom_data or {}), ros_distro=self.ros_distro)

    def _check_writable(self) -> None:
        if self.failure is not None:
            raise self.failure
        if self._closed:
            raise BagError(f'{self.mcap_path} is closed')

    def _fail(self, exc: OSError):
        kept = sum(c.messages for c in self._committed.values())
        reason = exc.strerror or str(exc)
        try:
            self._sink.cut(self._committed_pos)
        except OSError:
            pass
        self.failure = BagWriteError(
            f'{self.mcap_path}: write failed at offset {self._committed_pos}: {reason}; '
            f'the bag keeps the {kept} messages written before that offset', exc.errno)
        self._pending = {}
        self._pending_since = None
        raise self.failure from exc

    # --- closing ----------------------------------------------------------------------------
    def close(self, custom_data: dict | None = None) -> BagMetadata:
        """Finish the MCAP file (summary, footer) and write ``metadata.yaml``; idempotent.

        After a write failure the file is left cut at its last complete chunk (no summary) and
        ``metadata.yaml`` describes what it holds. Returns the metadata written.

        Raises
        ------
        BagWriteError
            ``metadata.yaml`` (or the summary) could not be written either; the data already
            in the ``.mcap`` file stays readable (``adaptive-control bag reindex`` rebuilds
            the metadata).
        """
        if self._closed:
            return self.metadata(custom_data)
        self._closed = True
        error = None
        if self.failure is None:
            pos = self._committed_pos
            try:
                self._mcap.finish()
                self._commit()
                self._sink.sync()
            except OSError as exc:
                error = exc
                try:
                    self._sink.cut(pos)
                except OSError:
                    pass
                self._pending = {}
        self._sink.close()
        meta = self.metadata(custom_data)
        what = 'the summary'
        if self._reserve is not None:   # the room kept for metadata.yaml on a full disk
            self._reserve.unlink(missing_ok=True)
            self._reserve = None
        try:
            write_metadata(self.bag_dir, meta)
        except OSError as exc:
            if error is None:
                what = 'metadata.yaml'
            error = error or exc
            metadata_path(self.bag_dir).unlink(missing_ok=True)
        if error is not None:
            exc = BagWriteError(
                f'{self.bag_dir}: closing the bag failed writing {what}: '
                f'{error.strerror or error}; {self.mcap_path} keeps {meta.message_count} '
                'messages (run `adaptive-control bag reindex` once there is space)', error.errno)
            self.failure = self.failure or exc
            raise exc
        return meta

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, *exc) -> None:
        self.close()


__all__ = ['BagError', 'BagExistsError', 'BagWriteError', 'BagWriter', 'MAX_CHUNK_DURATION',
           'prepare_bag_dir']

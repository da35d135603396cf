"""``metadata.yaml`` of a rosbag2 bag directory, format version 9 (ROS 2 Jazzy).

Layout (rosbag2_storage ``yaml.hpp``, version 9)::

    rosbag2_bagfile_information:
      version: 9
      storage_identifier: mcap
      duration: {nanoseconds: N}
      starting_time: {nanoseconds_since_epoch: N}
      message_count: N
      topics_with_message_count:
        - topic_metadata:
            name: /joint_states
            type: sensor_msgs/msg/JointState
            serialization_format: cdr
            offered_qos_profiles: [ {history: keep_last, depth: 10, ...} ]   # a sequence in v9
            type_description_hash: RIHS01_...
          message_count: N
      compression_format: ''
      compression_mode: ''
      relative_file_paths: [bag_0.mcap]
      files:
        - {path: bag_0.mcap, starting_time: {nanoseconds_since_epoch: N},
           duration: {nanoseconds: N}, message_count: N}
      custom_data: {key: value}          # strings only
      ros_distro: jazzy

Times are the messages' receive (log) times in nanoseconds since the Unix epoch;
``duration = last - first``. :func:`read_metadata` also reads versions 4..8 (QoS as a YAML
string, integer policies).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from . import qos as qos_mod

VERSION = 9
FILE_NAME = 'metadata.yaml'
ROOT_KEY = 'rosbag2_bagfile_information'


@dataclass
class TopicMetadata:
    """One topic of a bag with its message count."""

    name: str
    type: str
    serialization_format: str = 'cdr'
    offered_qos_profiles: list[dict] = field(default_factory=list)
    type_description_hash: str = ''
    message_count: int = 0

    def to_dict(self) -> dict:
        return {
            'topic_metadata': {
                'name': self.name,
                'type': self.type,
                'serialization_format': self.serialization_format,
                'offered_qos_profiles': [qos_mod.normalize(p) for p in self.offered_qos_profiles],
                'type_description_hash': self.type_description_hash,
            },
            'message_count': int(self.message_count),
        }


@dataclass
class FileInfo:
    """One storage file of a bag."""

    path: str
    starting_time_ns: int = 0
    duration_ns: int = 0
    message_count: int = 0

    def to_dict(self) -> dict:
        return {'path': self.path,
                'starting_time': {'nanoseconds_since_epoch': int(self.starting_time_ns)},
                'duration': {'nanoseconds': int(self.duration_ns)},
                'message_count': int(self.message_count)}


@dataclass
class BagMetadata:
    """Content of ``metadata.yaml`` (see the module docstring)."""

    topics: list[TopicMetadata] = field(default_factory=list)
    files: list[FileInfo] = field(default_factory=list)
    starting_time_ns: int = 0
    duration_ns: int = 0
    message_count: int = 0
    custom_data: dict[str, str] = field(default_factory=dict)
    ros_distro: str = 'jazzy'
    storage_identifier: str = 'mcap'
    compression_format: str = ''
    compression_mode: str = ''
    version: int = VERSION

    @property
    def relative_file_paths(self) -> list[str]:
        return [f.path for f in self.files]

    def topic_counts(self) -> dict[str, int]:
        """``{topic: message_count}``."""
        return {t.name: t.message_count for t in self.topics}

    def to_dict(self) -> dict:
        return {ROOT_KEY: {
            'version': VERSION,
            'storage_identifier': self.storage_identifier,
            'duration': {'nanoseconds': int(self.duration_ns)},
            'starting_time': {'nanoseconds_since_epoch': int(self.starting_time_ns)},
            'message_count': int(self.message_count),
            'topics_with_message_count': [t.to_dict() for t in self.topics],
            'compression_format': self.compression_format,
            'compression_mode': self.compression_mode,
            'relative_file_paths': self.relative_file_paths,
            'files': [f.to_dict() for f in self.files],
            'custom_data': {str(k): str(v) for k, v in self.custom_data.items()},
            'ros_distro': self.ros_distro,
        }}

    @classmethod
    def from_dict(cls, doc: Any, source: str = FILE_NAME) -> 'BagMetadata':
        """Parse a loaded ``metadata.yaml``; ValueError naming ``source`` and the field."""
        try:
            info = doc[ROOT_KEY]
            version = int(info['version'])
            topics = []
            for entry in info.get('topics_with_message_count') or []:
                tm = entry['topic_metadata']
                if version >= 9:
                    profiles = qos_mod.load(tm.get('offered_qos_profiles') or [])
                else:
                    profiles = qos_mod.load(tm.get('offered_qos_profiles') or '')
                topics.append(TopicMetadata(
                    name=str(tm['name']), type=str(tm['type']),
                    serialization_format=str(tm.get('serialization_format', 'cdr')),
                    offered_qos_profiles=profiles,
                    type_description_hash=str(tm.get('type_description_hash') or ''),
                    message_count=int(entry['message_count'])))
            files = []
            for f in info.get('files') or []:
                files.append(FileInfo(
                    path=str(f['path']),
                    starting_time_ns=int(f['starting_time']['nanoseconds_since_epoch']),
                    duration_ns=int(f['duration']['nanoseconds']),
                    message_count=int(f['message_count'])))
            if not files:
                files = [FileInfo(path=str(p)) for p in info.get('relative_file_paths') or []]
            return cls(
                topics=topics, files=files,
                starting_time_ns=int(info['starting_time']['nanoseconds_since_epoch']),
                duration_ns=int(info['duration']['nanoseconds']),
                message_count=int(info['message_count']),
                custom_data={str(k): str(v) for k, v in (info.get('custom_data') or {}).items()},
                ros_distro=str(info.get('ros_distro') or ''),
                storage_identifier=str(info.get('storage_identifier', '')),
                compression_format=str(info.get('compression_format') or ''),
                compression_mode=str(info.get('compression_mode') or ''),
                version=version)
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise ValueError(f'{source}: not a rosbag2 metadata file ({type(exc).__name__}: '
                             f'{exc})') from None


def metadata_path(bag_dir) -> Path:
    """``<bag_dir>/metadata.yaml``."""
    return Path(bag_dir) / FILE_NAME


def write_metadata(bag_dir, metadata: BagMetadata) -> Path:
    """Write ``metadata.yaml`` atomically (temporary file + rename); return its path."""
    path = metadata_path(bag_dir)
    tmp = path.with_name(path.name + '.tmp')
    text = yaml.safe_dump(metadata.to_dict(), sort_keys=False, default_flow_style=False)
    try:
        with open(tmp, 'w') as f:
            f.write(text)
            f.flush()
        tmp.replace(path)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise
    return path


def read_metadata(bag_dir) -> BagMetadata | None:
    """Read ``<bag_dir>/metadata.yaml``; ``None`` if there is none.

    Raises
    ------
    ValueError
        If the file is not valid YAML or not rosbag2 metadata (the message names the file).
    """
    path = metadata_path(bag_dir)
    if not path.is_file():
        return None
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f'{path}: not valid YAML: {exc}') from None
    return BagMetadata.from_dict(doc, str(path))


__all__ = ['BagMetadata', 'FILE_NAME', 'FileInfo', 'TopicMetadata', 'VERSION',
           'metadata_path', 'read_metadata', 'write_metadata']

"""``adaptive-control bag {info,reindex} BAG``: inspect and repair rosbag2 MCAP bags.

``info`` prints what ``ros2 bag info`` prints (files, size, duration, start/end, per-topic type,
count and QoS), read from the data itself, then anything wrong: truncated or corrupt records
(file and byte offset), undecodable types, a ``metadata.yaml`` that is missing or disagrees
with the data. ``reindex`` rewrites ``metadata.yaml`` from the data; ``reindex --repair`` also
rewrites damaged ``.mcap`` files as finished ones (originals kept as ``*.mcap.damaged``).

Exit codes: 0 clean; 3 the data is damaged (everything readable was still shown / indexed);
2 not a bag or bad usage.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import sys

from .reader import BagReader, BagSummary, check_metadata
from .writer import BagError
from . import robot as robot_mod
from .reindex import reindex

EXIT_DAMAGED = 3


def _size(n: int) -> str:
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if n < 1024 or unit == 'GiB':
            return f'{n:.1f} {unit}' if unit != 'B' else f'{n} B'
        n /= 1024.0
    return f'{n} B'


def _stamp(ns: int) -> str:
    t = _dt.datetime.fromtimestamp(ns * 1e-9, tz=_dt.timezone.utc)
    return f'{t.strftime("%b %d %Y %H:%M:%S.%f")[:-3]} UTC ({ns * 1e-9:.9f})'


def _robot_line(custom: dict | None) -> str | None:
    """``Robot: NAME (sha256 ...)`` from ``custom_data``, or None if it names no robot."""
    custom = custom or {}
    if robot_mod.SHA_KEY not in custom:
        return None
    return (f'Robot:             {custom.get(robot_mod.NAME_KEY) or "(unnamed)"} (URDF sha256 '
            f'{custom[robot_mod.SHA_KEY]}, {custom.get(robot_mod.BYTES_KEY, "?")} bytes)')


def format_info(summary: BagSummary, metadata_issues: list[str],
                custom_data: dict | None = None) -> str:
    """Return the human-readable ``bag info`` text (``custom_data``: names the robot)."""
    size = sum(f.stat().st_size for f in summary.files if f.exists())
    lines = [
        f'Files:             {", ".join(f.name for f in summary.files)}',
        f'Bag size:          {_size(size)}',
        'Storage id:        mcap',
        f'ROS Distro:        {summary.ros_distro or "?"}',
        f'Duration:          {summary.duration_ns * 1e-9:.9f}s',
    ]
    if summary.message_count:
        lines += [f'Start:             {_stamp(summary.start_ns)}',
                  f'End:               {_stamp(summary.end_ns)}']
    lines.append(f'Messages:          {summary.message_count}')
    robot = _robot_line(custom_data)
    if robot:
        lines.append(robot)
    first = True
    for t in sorted(summary.topics.values(), key=lambda t: t.name):
        q = t.offered_qos_profiles[0] if t.offered_qos_profiles else None
        qos = (f' | QoS: {q["reliability"]}/{q["durability"]}/depth {q["depth"]}'
               if q else '')
        label = 'Topic information: ' if first else '                   '
        lines.append(f'{label}Topic: {t.name} | Type: {t.type} | Count: {t.message_count} | '
                     f'Serialization Format: {t.serialization_format}{qos}')
        first = False
    for name, done in summary.finished.items():
        if not done:
            lines.append(f'Unfinished file:   {name} (no summary/footer: the recorder did not '
                         'close it)')
    if summary.problems:
        lines.append('Problems:')
        lines += [f'  {p.kind}: {p}' for p in summary.problems]
    if metadata_issues:
        lines.append('metadata.yaml:     ' + '; '.join(metadata_issues)
                     + ' (run `adaptive-control bag reindex` to rebuild it)')
    return '\n'.join(lines)


def _summary_json(summary: BagSummary, metadata_issues: list[str],
                  custom_data: dict | None = None) -> dict:
    return {
        'custom_data': dict(custom_data or {}),
        'files': [str(f) for f in summary.files],
        'message_count': summary.message_count,
        'start_ns': summary.start_ns, 'end_ns': summary.end_ns,
        'duration_ns': summary.duration_ns, 'ros_distro': summary.ros_distro,
        'topics': {name: {'type': t.type, 'count': t.message_count,
                          'serialization_format': t.serialization_format,
                          'schema_encoding': t.schema_encoding,
                          'type_description_hash': t.type_description_hash,
                          'offered_qos_profiles': t.offered_qos_profiles}
                   for name, t in summary.topics.items()},
        'finished': summary.finished,
        'problems': [{'file': p.file, 'offset': p.offset, 'kind': p.kind, 'reason': p.reason}
                     for p in summary.problems],
        'metadata_issues': metadata_issues,
    }


def cmd_info(args) -> int:
    reader = BagReader(args.bag)
    summary = reader.scan()
    issues = check_metadata(summary, reader.metadata) if reader.bag_dir.is_dir() else []
    if reader.metadata_error:
        issues = [reader.metadata_error]
    custom = reader.metadata.custom_data if reader.metadata is not None else {}
    if args.json:
        print(json.dumps(_summary_json(summary, issues, custom), indent=2))
    else:
        print(format_info(summary, issues, custom))
    damaged = [p for p in summary.problems if p.kind in ('truncated', 'corrupt')]
    return EXIT_DAMAGED if damaged else 0


def cmd_reindex(args) -> int:
    meta, summary = reindex(args.bag, repair=args.repair)
    print(f'{args.bag}/metadata.yaml: {meta.message_count} messages on {len(meta.topics)} '
          f'topics, {meta.duration_ns * 1e-9:.3f} s')
    for p in summary.problems:
        print(f'warning: {p.kind}: {p}', file=sys.stderr)
    if 'repaired' in meta.custom_data:
        print(f"repaired: {meta.custom_data['repaired']} (damaged originals kept as "
              '*.mcap.damaged)')
    damaged = [p for p in summary.problems if p.kind in ('truncated', 'corrupt')]
    return EXIT_DAMAGED if damaged and args.strict else 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='adaptive-control bag',
                                     description='Inspect and repair rosbag2 MCAP bags.')
    sub = parser.add_subparsers(dest='command', required=True)
    p = sub.add_parser('info', help='topics, counts, times and problems of a bag')
    p.add_argument('bag', help='bag directory or .mcap file')
    p.add_argument('--json', action='store_true', help='machine-readable output')
    p.set_defaults(func=cmd_info)
    p = sub.add_parser('reindex', help='rewrite metadata.yaml from the .mcap data')
    p.add_argument('bag', help='bag directory')
    p.add_argument('--repair', action='store_true',
                   help='also rewrite damaged .mcap files as finished ones (original kept as '
                   '.mcap.damaged)')
    p.add_argument('--strict', action='store_true',
                   help=f'exit {EXIT_DAMAGED} if the data is truncated or corrupt')
    p.set_defaults(func=cmd_reindex)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except BagError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())

"""The ``adaptive-control`` command: one entry point, one subcommand per job.

Each subcommand is a module with ``main(argv) -> int`` that owns its own options; this file
only dispatches, so ``adaptive-control simulate --help`` shows the simulator's options.
"""
from __future__ import annotations

import importlib
import sys
from . import __version__

SUBCOMMANDS = {
    'simulate': ('adaptive_control.simulate', 'offline closed-loop simulation of one law'),
    'bringup': ('adaptive_control.bringup', 'start sim_plant + controller (+ recorder)'),
    'demo': ('adaptive_control.demo', 'the three laws through the ROS graph, then compare'),
    'compare': ('adaptive_control.compare.report', 'metrics and plots from bags'),
    'bag': ('adaptive_control.bag.cli', 'bag info / reindex'),
    'replay': ('adaptive_control.nodes.replay', 'republish a bag, or re-run a law on it'),
    'params': ('adaptive_control.config.nodes', 'print the complete node parameters of a robot'),
    'discovery-server': ('adaptive_control.discovery_server',
                         'the Fast DDS discovery server (its libraries found)'),
    'study': ('adaptive_control.studies.command',
              'studies: rate | gains | noise | payload | mismatch'),
}


def _usage() -> str:
    lines = ['usage: adaptive-control <command> [options]', '', 'commands:']
    lines += [f'  {name:<10} {help_}' for name, (_, help_) in SUBCOMMANDS.items()]
    lines += ['  version    print the version', '',
              "'adaptive-control <command> --help' for a command's options."]
    return '\n'.join(lines)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ('-h', '--help'):
        print(_usage())
        return 0 if argv else 2
    command, rest = argv[0], argv[1:]
    if command == 'version':
        print(__version__)
        return 0
    if command not in SUBCOMMANDS:
        print(f'adaptive-control: unknown command {command!r}\n\n{_usage()}', file=sys.stderr)
        return 2
    module = importlib.import_module(SUBCOMMANDS[command][0])
    return int(module.main(rest) or 0)


if __name__ == '__main__':
    sys.exit(main())

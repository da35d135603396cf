"""Test "hosts": Linux network namespaces on one virtual LAN.

Each host is a network namespace with its own loopback and one interface ``eth0`` holding a
link-local address ``169.254.1.<i>/16`` (nothing is routed out of it). The hosts' ``eth0``
are veth pairs whose other ends are ports of a bridge ``br0`` in one more namespace, the
*switch*; so a host can be cut off (:meth:`Lan.cut`, its switch port down: the cable pulled
out, the host's own interface stays up) and packets can be dropped at random on a host's
interface with nftables (:meth:`Lan.drop`). The root namespace (the test process, the other
workstreams' graphs) is not touched: every link is created inside the namespaces.

Names are unique per process: ``ac<pid>x<k>-<host>``; :func:`sweep_stale` deletes the
namespaces of processes that no longer exist (a test run killed with SIGKILL), and
:meth:`Lan.close` (also run at interpreter exit and on SIGTERM) deletes this process's.

A command runs on a host through ``ip netns exec NAME cmd...`` (:meth:`Lan.command`; ``ip``
execs the command, so its pid is the command's), with :meth:`Lan.env`: the ROS environment of
:func:`adaptive_control.testing.harness.ros_env` with discovery across the LAN
(``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``, or a discovery server) and **UDPv4 only**
(``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``): namespaces share ``/dev/shm``, so Fast DDS' default
shared-memory transport would carry the data past the veth links, which real hosts cannot
do.

Needs root (``CAP_SYS_ADMIN`` and ``CAP_NET_ADMIN``) and iproute2; :func:`unavailable` says
why not, for a skip. nftables (``nft``) is needed only for :meth:`Lan.drop`
(:func:`ensure_nft` installs it with apt-get when missing).
"""
from __future__ import annotations

import atexit
import itertools
import os
import re
import shutil
import signal
import subprocess
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

#: link-local subnet of the test LAN (RFC 3927: never routed)
SUBNET_PREFIX = '169.254.1.'
PREFIX_LEN = 16
_NAME = re.compile(r'^ac(\d+)x\d+-')
_counter = itertools.count()
_open: list['Lan'] = []
_lock = threading.Lock()


class NetnsError(RuntimeError):
    """A namespace, link or rule could not be set up (the message holds the command)."""


def _run(cmd: Sequence[str], check: bool = True, timeout: float = 20.0
         ) -> subprocess.CompletedProcess:
    proc = subprocess.run(list(cmd), capture_output=True, text=True, timeout=timeout)
    if check and proc.returncode != 0:
        raise NetnsError(f'{" ".join(cmd)}: exit {proc.returncode}: '
                         f'{(proc.stderr or proc.stdout).strip()}')
    return proc


def unavailable() -> str | None:
    """Why network namespaces cannot be made here (``None`` if they can).

    Tries for real: creates and deletes a namespace with a veth pair.
    """
    if shutil.which('ip') is None:
        return 'iproute2 (the ip command) is not installed'
    if os.geteuid() != 0:
        return 'network namespaces need root (CAP_SYS_ADMIN, CAP_NET_ADMIN); running as uid ' \
               f'{os.geteuid()}'
    name = f'ac{os.getpid()}x{next(_counter)}-probe'
    try:
        _run(['ip', 'netns', 'add', name])
    except (NetnsError, OSError, subprocess.TimeoutExpired) as exc:
        return f'cannot create a network namespace: {exc}'
    try:
        _run(['ip', '-n', name, 'link', 'add', 'a0', 'type', 'veth', 'peer', 'name', 'b0'])
    except (NetnsError, OSError, subprocess.TimeoutExpired) as exc:
        return f'cannot create a veth pair: {exc}'
    finally:
        _run(['ip', 'netns', 'del', name], check=False)
    return None


def ensure_nft() -> str | None:
    """Make sure ``nft`` exists (apt-get install nftables if root); the reason if not."""
    if shutil.which('nft'):
        return None
    if os.geteuid() != 0 or shutil.which('apt-get') is None:
        return 'nftables (nft) is not installed and cannot be installed here (no root/apt-get)'
    env = dict(os.environ, DEBIAN_FRONTEND='noninteractive')
    install = ['apt-get', 'install', '-y', '-qq', 'nftables']
    for cmds in ([install], [['apt-get', 'update', '-qq'], install]):
        for cmd in cmds:
            subprocess.run(cmd, capture_output=True, env=env, timeout=300)
        if shutil.which('nft'):
            return None
    return 'nftables (nft) is missing and apt-get install nftables failed'


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def sweep_stale() -> list[str]:
    """Delete the namespaces left by processes that are gone; return their names."""
    proc = _run(['ip', 'netns', 'list'], check=False)
    gone = []
    for line in proc.stdout.splitlines():
        name = line.split()[0] if line.split() else ''
        m = _NAME.match(name)
        if m and not _alive(int(m[1])):
            _run(['ip', 'netns', 'del', name], check=False)
            gone.append(name)
    return gone


@dataclass(frozen=True)
class Host:
    """One host of a :class:`Lan`: its namespace, address and switch port."""

    name: str
    netns: str
    address: str
    port: str     # its veth end on the switch (in the switch namespace)


class Lan:
    """``names`` hosts on one switch (see the module docstring).

    Parameters
    ----------
    names : sequence of str
        Host names (short words: ``plant``, ``controller``, ``recorder``).
    """

    def __init__(self, names: Sequence[str]):
        if len(set(names)) != len(names) or not names:
            raise ValueError(f'host names must be distinct and not empty: {list(names)}')
        tag = f'ac{os.getpid()}x{next(_counter)}'
        self.tag = tag
        self.switch = f'{tag}-switch'
        self.hosts: dict[str, Host] = {}
        self._netns: list[str] = []
        with _lock:
            _open.append(self)
        try:
            self._add_netns(self.switch)
            self._ip(self.switch, 'link', 'add', 'br0', 'type', 'bridge', 'mcast_snooping', '0')
            self._ip(self.switch, 'link', 'set', 'br0', 'up')
            for i, name in enumerate(names, start=1):
                self._add_host(name, i)
        except BaseException:
            self.close()
            raise

    # --- set-up -------------------------------------------------------------------------------
    def _add_netns(self, netns: str) -> None:
        _run(['ip', 'netns', 'add', netns])
        self._netns.append(netns)
        self._ip(netns, 'link', 'set', 'lo', 'up')

    @staticmethod
    def _ip(netns: str, *args: str) -> None:
        _run(['ip', '-n', netns, *args])

    def _add_host(self, name: str, i: int) -> None:
        netns = f'{self.tag}-{name}'
        port = f'p{i}-{name}'[:15]
        address = f'{SUBNET_PREFIX}{i}'
        self._add_netns(netns)
        # both ends are created inside the namespaces: nothing appears in the root namespace
        self._ip(self.switch, 'link', 'add', port, 'type', 'veth', 'peer', 'name', 'eth0',
                 'netns', netns)
        self._ip(self.switch, 'link', 'set', port, 'master', 'br0', 'up')
        self._ip(netns, 'addr', 'add', f'{address}/{PREFIX_LEN}', 'dev', 'eth0')
        self._ip(netns, 'link', 'set', 'eth0', 'up')
        # multicast (SPDP discovery) and anything else leave through eth0
        self._ip(netns, 'route', 'add', 'default', 'dev', 'eth0')
        self.hosts[name] = Host(name, netns, address, port)

    # --- use ----------------------------------------------------------------------------------
    def __getitem__(self, name: str) -> Host:
        try:
            return self.hosts[name]
        except KeyError:
            raise KeyError(f'no host {name!r} on this LAN (hosts: {", ".join(self.hosts)})') \
                from None

    def command(self, host: str, cmd: Sequence[str]) -> list[str]:
        """``cmd`` to run on ``host`` (``ip netns exec <netns> cmd...``)."""
        return ['ip', 'netns', 'exec', self[host].netns, *[str(c) for c in cmd]]

    def run(self, host: str, cmd: Sequence[str], check: bool = True, timeout: float = 20.0
            ) -> subprocess.CompletedProcess:
        """Run ``cmd`` on ``host`` and wait (stdout/stderr captured)."""
        return _run(self.command(host, cmd), check=check, timeout=timeout)

    def env(self, domain_id: int, log_dir, discovery: str = 'subnet') -> dict:
        """ROS environment for a process on any host of this LAN (see the module docstring).

        ``discovery``: ``subnet`` or ``server:ADDR:PORT`` (or ``localhost``: only the
        processes of one host see each other), through
        :func:`adaptive_control.launch_config.discovery_env`; ``None``: no discovery variable (the
        caller adds them).
        """
        from adaptive_control.launch_config import discovery_env

        from . import harness

        env = harness.ros_env(domain_id, log_dir)
        for key in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DISCOVERY_SERVER',
                    'ROS_SUPER_CLIENT', 'ROS_STATIC_PEERS'):
            env.pop(key, None)
        if discovery is not None:
            env.update(discovery_env(discovery))
        env['FASTDDS_BUILTIN_TRANSPORTS'] = 'UDPv4'
        return env

    def cut(self, host: str) -> None:
        """Pull ``host``'s cable: its switch port down (its own ``eth0`` stays up)."""
        self._ip(self.switch, 'link', 'set', self[host].port, 'down')

    def restore(self, host: str) -> None:
        """Plug ``host``'s cable back in."""
        self._ip(self.switch, 'link', 'set', self[host].port, 'up')

    def drop(self, host: str, percent: float) -> None:
        """Drop ``percent`` % of the UDP packets in and out of ``host``'s ``eth0`` at random.

        nftables ``numgen random mod 1000 < n`` rules in the host's namespace (its loopback is
        untouched); ``percent = 0`` removes them.
        """
        netns = self[host].netns
        _run(['ip', 'netns', 'exec', netns, 'nft', 'delete', 'table', 'inet', 'acfault'],
             check=False)
        if percent <= 0:
            return
        n = int(round(percent * 10))
        if not 0 < n <= 1000:
            raise ValueError(f'drop percent must be in (0, 100], got {percent}')
        rules = (
            'table inet acfault {\n'
            '  chain input { type filter hook input priority 0; policy accept;\n'
            f'    iifname "eth0" meta l4proto udp numgen random mod 1000 < {n} counter drop\n'
            '  }\n'
            '  chain output { type filter hook output priority 0; policy accept;\n'
            f'    oifname "eth0" meta l4proto udp numgen random mod 1000 < {n} counter drop\n'
            '  }\n'
            '}\n')
        proc = subprocess.run(['ip', 'netns', 'exec', netns, 'nft', '-f', '-'], input=rules,
                              capture_output=True, text=True, timeout=20)
        if proc.returncode != 0:
            raise NetnsError(f'nft in {netns}: {proc.stderr.strip()}')

    def dropped(self, host: str) -> int:
        """Packets the :meth:`drop` rules of ``host`` have dropped so far (in + out)."""
        proc = _run(['ip', 'netns', 'exec', self[host].netns, 'nft', 'list', 'table', 'inet',
                     'acfault'], check=False)
        return sum(int(m) for m in re.findall(r'counter packets (\d+)', proc.stdout))

    def close(self) -> None:
        """Delete every namespace of this LAN (their links go with them); idempotent.

        Processes still running in a namespace keep it alive until they exit: stop them first.
        """
        for netns in reversed(self._netns):
            _run(['ip', 'netns', 'del', netns], check=False)
        self._netns = []
        with _lock:
            if self in _open:
                _open.remove(self)

    def __enter__(self) -> 'Lan':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f'Lan({self.tag}: ' + ', '.join(
            f'{h.name}={h.address}' for h in self.hosts.values()) + ')'


def close_all() -> None:
    """Delete the namespaces of every :class:`Lan` of this process still open."""
    for lan in list(_open):
        lan.close()


def _on_sigterm(signum, frame):
    close_all()
    signal.signal(signum, signal.SIG_DFL)
    os.kill(os.getpid(), signum)


def install_cleanup() -> None:
    """Close every LAN at interpreter exit and on SIGTERM (Ctrl-C runs the fixtures' teardown)."""
    atexit.register(close_all)
    if threading.current_thread() is threading.main_thread() and \
            signal.getsignal(signal.SIGTERM) in (signal.SIG_DFL, None):
        signal.signal(signal.SIGTERM, _on_sigterm)


def log_dir_of(base, host: str) -> Path:
    """``ROS_LOG_DIR`` of processes on ``host`` under ``base``."""
    path = Path(base) / host
    path.mkdir(parents=True, exist_ok=True)
    return path

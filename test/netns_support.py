"""pytest fixtures for tests across "hosts" (network namespaces).

- ``netns_ok`` -> skips the test (with the reason) where namespaces cannot be made: not root,
  no iproute2, no ``ip netns add``; never passes silently;
- ``nft_ok`` -> as ``netns_ok``, and installs nftables when missing (CI: root, fresh machine);
- ``hosts`` -> ``hosts(*names) -> Cluster``: a :class:`adaptive_control.testing.netns.Lan` of
  those hosts on one switch, a ROS domain leased for the test, and ``Cluster.start(host, exe,
  *args)`` to run a process on a host. At teardown (also after a failure or Ctrl-C) every
  process gets SIGINT, then SIGKILL of its group, and the namespaces are deleted.

Import the fixtures into a test module with ``from netns_support import *  # noqa``.
"""
from __future__ import annotations

import signal
from pathlib import Path

import pytest

from adaptive_control.testing import harness, netns

__all__ = ['netns_ok', 'nft_ok', 'hosts', 'Cluster']

_reason: list = []


def _unavailable() -> str | None:
    if not _reason:
        _reason.append(netns.unavailable())
        if _reason[0] is None:
            netns.sweep_stale()
            netns.install_cleanup()
    return _reason[0]


@pytest.fixture
def netns_ok():
    """Skip (naming the reason) unless network namespaces can be created here."""
    reason = _unavailable()
    if reason:
        pytest.skip(f'network namespaces unavailable: {reason}')


@pytest.fixture
def nft_ok(netns_ok):
    """Skip unless nftables works (installed with apt-get when missing)."""
    reason = netns.ensure_nft()
    if reason:
        pytest.skip(reason)


class Cluster:
    """Hosts of one test: the LAN, the domain, the processes started on the hosts."""

    def __init__(self, lan: netns.Lan, domain_id: int, tmp_path: Path):
        self.lan = lan
        self.domain_id = domain_id
        self.tmp_path = tmp_path
        self.procs: list[harness.RosProcess] = []
        self._names: dict[str, int] = {}

    def __getitem__(self, host: str) -> netns.Host:
        return self.lan[host]

    def env(self, host: str, discovery: str | None = 'subnet') -> dict:
        """ROS environment of a process on ``host`` (:meth:`netns.Lan.env`)."""
        return self.lan.env(self.domain_id, netns.log_dir_of(self.tmp_path / 'ros_log', host),
                            discovery)

    def start(self, host: str, exe: str, *args, name: str | None = None,
              discovery: str | None = 'subnet', env: dict | None = None
              ) -> harness.RosProcess:
        """Start installed executable ``exe`` (or a path) with ``args`` on ``host``.

        Its output goes to ``<tmp_path>/<host>.<name>.log``; ``env`` is added to
        :meth:`env`.
        """
        path = exe if '/' in exe else harness.RosProcess._resolve(exe)
        base = f'{host}.{name or Path(exe).name}'
        self._names[base] = self._names.get(base, 0) + 1
        log = base if self._names[base] == 1 else f'{base}.{self._names[base]}'
        full_env = self.env(host, discovery)
        full_env.update(env or {})
        proc = harness.RosProcess(self.lan.command(host, [path, *args]), env=full_env,
                                  log_path=self.tmp_path / f'{log}.log', name=base)
        self.procs.append(proc)
        return proc

    def stop_all(self) -> None:
        """SIGINT every process still running, then wait (SIGKILL of the group after 10 s)."""
        for proc in reversed(self.procs):
            if proc.running():
                proc.send_signal(signal.SIGINT)
        for proc in reversed(self.procs):
            proc.finish(timeout=10)


@pytest.fixture
def hosts(netns_ok, tmp_path, monkeypatch):
    """Yield ``make(*names) -> Cluster`` (see the module docstring)."""
    made: list[Cluster] = []
    leases = []

    def make(*names: str) -> Cluster:
        lease = harness.allocate_domain()
        leases.append(lease)
        cluster = Cluster(netns.Lan(names), lease.domain_id, tmp_path)
        made.append(cluster)
        return cluster

    monkeypatch.setenv('ROS_LOG_DIR', str(tmp_path / 'ros_log'))
    try:
        yield make
    finally:
        for cluster in made:
            try:
                cluster.stop_all()
            finally:
                cluster.lan.close()
        for lease in leases:
            lease.release()

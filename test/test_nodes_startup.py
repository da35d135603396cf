"""A node stops at once when asked, at any point of its start-up.

Start-up takes seconds on a loaded machine (importing numpy, SciPy, Pinocchio and rclpy,
loading the URDF model, loading the compiled kernels, declaring the parameters). A SIGINT in
that time must not wait for the start-up to finish: the node stops building itself, destroys
what it built and exits, within 2 s. A SIGINT while the entry point imports the node's module
is a clean stop too (:mod:`adaptive_control.entry`: exit 0, even where numpy turned the
interrupt into an ``ImportError``); only in the interpreter's own first milliseconds does
Python's SIGINT handling end the process (-SIGINT).
"""
from __future__ import annotations

import signal
import time

import pytest

pytestmark = [pytest.mark.ros]

#: executables with a slow start-up: the Panda's URDF model (p = 57) and its MuJoCo plant
NODES = {
    'controller': ('controller', '--ros-args', '-p', 'robot:=panda'),
    'sim_plant': ('sim_plant', '--ros-args', '-p', 'robot:=panda', '-p', 'engine:=mujoco',
                  '-p', 'mode:=lockstep'),
}


@pytest.mark.parametrize('delay', [0.5, 1.5, 3.0])
@pytest.mark.parametrize('node', sorted(NODES))
def test_sigint_during_start_up_stops_the_node_within_2_s(launch, node, delay):
    proc = launch(*NODES[node], name=node)
    time.sleep(delay)
    assert proc.running(), proc.output()
    sent = time.monotonic()
    proc.send_signal(signal.SIGINT)
    code = proc.wait(10.0)
    waited = time.monotonic() - sent
    assert code in (0, -signal.SIGINT), (code, proc.output())
    assert 'Traceback' not in proc.output() or code == -signal.SIGINT, proc.output()
    assert waited < 2.0, (f'{node} took {waited:.2f} s to stop after SIGINT at '
                          f'{delay} s into its start-up', proc.output())


def test_an_interrupted_import_is_a_clean_exit_and_other_import_errors_are_not(tmp_path,
                                                                               monkeypatch):
    """A KeyboardInterrupt that numpy turned into an ImportError: the entry exits 0."""
    from adaptive_control import entry
    (tmp_path / 'interrupted_mod.py').write_text(
        'try:\n    raise KeyboardInterrupt\n'
        'except KeyboardInterrupt as exc:\n    raise ImportError("C-extensions failed") from exc\n')
    (tmp_path / 'broken_mod.py').write_text('raise ImportError("no such library")\n')
    (tmp_path / 'fine_mod.py').write_text('def main():\n    return 7\n')
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(SystemExit) as stop:
        entry.run('interrupted_mod')
    assert stop.value.code == 0
    with pytest.raises(ImportError, match='no such library'):
        entry.run('broken_mod')
    assert entry.run('fine_mod') == 7


def test_a_node_whose_constructor_is_interrupted_is_destroyed(ros_domain):
    """The half-built node is destroyed before the interrupt goes on (not left to the GC)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    from adaptive_control.nodes.common import _build
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    built = []

    class Interrupted(Node):
        def __init__(self):
            super().__init__('interrupted', context=context)
            built.append(self)
            self.create_timer(1.0, lambda: None)
            raise KeyboardInterrupt

    try:
        with pytest.raises(KeyboardInterrupt):
            _build(Interrupted)
        (node,) = built
        assert list(node.timers) == []         # destroy_node() destroyed what it had built
        with pytest.raises(Exception):
            with node.handle:
                pass
    finally:
        context.try_shutdown()

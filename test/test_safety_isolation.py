"""Isolation defaults and the SROS2 plumbing of the bringup.

The PyPI Fast DDS 2.14 wheel is built without DDS Security, so a secured graph cannot run
here (docs/security.md); what is tested: the isolated environment of the children, the
enclave pre-check, and that an enforced enclave reaches rcl (the nodes then fail with a clear
error, not a traceback, and the bringup reports it).
"""
from __future__ import annotations

import pytest

from adaptive_control.testing import harness
from adaptive_control import bringup


def test_graph_env_defaults_to_localhost_and_the_given_domain(tmp_path):
    env = bringup.graph_env(77, tmp_path, base={'PATH': '/usr/bin'})
    assert env['ROS_DOMAIN_ID'] == '77'
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'].endswith('fastdds_profile.xml')
    assert 'ROS_SECURITY_ENABLE' not in env
    # an explicit choice of the user is kept
    env = bringup.graph_env(77, tmp_path, base={'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'})
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    assert bringup.DEFAULT_DOMAIN_ID == 42
    assert 42 in harness.MANUAL_DOMAIN_IDS and 42 not in harness.DOMAIN_IDS


def test_graph_env_with_a_keystore(tmp_path):
    env = bringup.graph_env(77, tmp_path, base={}, keystore=str(tmp_path))
    assert env['ROS_SECURITY_KEYSTORE'] == str(tmp_path.resolve())
    assert env['ROS_SECURITY_ENABLE'] == 'true' and env['ROS_SECURITY_STRATEGY'] == 'Enforce'
    env = bringup.graph_env(77, tmp_path, base={'ROS_SECURITY_STRATEGY': 'Permissive'},
                            keystore=str(tmp_path))
    assert env['ROS_SECURITY_STRATEGY'] == 'Permissive'


def test_test_processes_are_isolated(ros_env_dict, ros_domain):
    assert ros_env_dict['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert ros_env_dict['ROS_DOMAIN_ID'] == str(ros_domain)
    assert ros_domain not in harness.MANUAL_DOMAIN_IDS
    assert 'ROS_STATIC_PEERS' not in ros_env_dict


@pytest.mark.ros
def test_bringup_checks_the_enclaves_first(launch, ros_domain, tmp_path):
    ks = tmp_path / 'keystore'
    proc = launch('adaptive-control', 'bringup', '--domain-id', str(ros_domain), '--keystore',
                  str(ks), name='bringup_nodir')
    assert proc.wait(30) == 2 and 'no such directory' in proc.output()
    (ks / 'enclaves' / 'adaptive_control' / 'sim_plant').mkdir(parents=True)
    proc = launch('adaptive-control', 'bringup', '--domain-id', str(ros_domain), '--keystore',
                  str(ks), '--record', str(tmp_path / 'bag'), name='bringup_missing')
    assert proc.wait(30) == 2
    out = proc.output()
    for enclave in ('/adaptive_control/adaptive_controller', '/adaptive_control/recorder',
                    '/adaptive_control/bringup'):
        assert enclave in out, out
    assert '/adaptive_control/sim_plant' not in out.split('missing enclave(s)')[1].split('(')[0]
    assert 'ros2 security create_enclave' in out
    assert not (tmp_path / 'bag').exists()


@pytest.mark.ros
def test_enforced_enclave_reaches_rcl(launch, ros_domain, tmp_path):
    """Enclave directories without keys: rcl finds the enclave, the node cannot be created.

    Here: no DDS Security in the RMW; on a full install: no certificates.
    """
    ks = tmp_path / 'keystore'
    for name in bringup.ENCLAVES.values():
        (ks / 'enclaves' / name.lstrip('/')).mkdir(parents=True)
    logs = tmp_path / 'logs'
    proc = launch('adaptive-control', 'bringup', '--domain-id', str(ros_domain), '--keystore',
                  str(ks), '--duration', '0.1', '--log-dir', str(logs), name='bringup')
    assert proc.wait(60) == 1, proc.output()
    out = proc.output()
    assert 'SROS2 keystore' in out and 'FAILED' in out, out
    ctrl_log = (logs / 'controller.log').read_text()
    assert 'enclaves/adaptive_control/adaptive_controller' in ctrl_log, ctrl_log
    assert 'error: cannot create the node' in ctrl_log and 'Traceback' not in ctrl_log, ctrl_log

"""End to end, CAN in the loop: supervisor -> motor_driver -> CAN -> emulated VESCs -> measured
rpm -> physics_sim -> sensors -> gap_estimator -> supervisor, at real time.

A shortened closed-loop drive (lift off, 0.5 m/s, stop, land) through ``bringup
can_in_the_loop:=true`` with four emulated VESCs at the firmware's default set-point ramp
(25000 ERPM/s) and at the prototype's (28000 ERPM/s), which the supervisor is told too; the
rest as the prototype's config sets it.
The full drive, at both ramps and measured: docs/lockstep.md, "CAN in the loop".

It runs at real time, so it needs the CPU when it needs it: on this project's shared 2-core
machine at a load average of 8 from other tenants, with every process of ours under nice 19,
two flights of eight went to FAULT on a stale measured rpm (once with stale gap estimates
too), as the car itself would; docs/lockstep.md ("Open: the driver falls silent").  In a
fresh-clone suite beside two busy loops motor_driver was held off for 0.34 s once, past the
supervisor's 0.25 s `rpm_timeout_s`.  This test is of the loop, not of a real-time graph's
timing margins on a machine it shares: the supervisor waits 1 s for measured rpm and gap
estimates here (the FAULT on a stale input has tests of its own), so only a driver silent for
longer fails it.
"""

from __future__ import annotations

import subprocess

import numpy as np
import pytest
import yaml

from rosproc import executable, REPO
from pmeds_ros.params_files import load_sections
from pmeds_ros.tools.bag_series import read_bag
from pmeds_ros.tools.report import load_config
from pmeds_ros.tools.run_summary import summarize
from test_bringup_sim import marked_env, marked_processes

FIRMWARE_DEFAULT_RAMP = 25000.0     # ERPM/s, MCCONF_S_PID_RAMP_ERPMS_S
PROTOTYPE_RAMP = 28000.0            # config/prototype.yaml
IDLE = 0
#: The supervisor's input timeouts in this test (prototype: 0.25 s rpm, see the docstring).
INPUT_TIMEOUTS = {'rpm_timeout_s': 1.0, 'gap_timeout_s': 1.0}

SCENARIO = {
    'name': 'can_loop_short',
    'description': 'lift off, 0.5 m/s, stop, land through CAN and emulated VESCs',
    'bringup': {'can_in_the_loop': True, 'interface': 'virtual', 'channel': 'loop_e2e',
                'emulate_controllers': True},
    'steps': [
        {'wait_until': {'mode': 'IDLE'}, 'timeout': 30},
        {'levitate': True, 'retry_for': 15},
        {'wait_until': {'mode': 'HOVER'}, 'timeout': 25},
        {'wait': 1.0},
        {'twist': {'linear_x': 0.5, 'angular_z': 0.0}, 'until': {'speed_ge': 0.47},
         'timeout': 10, 'label': 'accelerate'},
        {'twist': {'linear_x': 0.0, 'angular_z': 0.0}, 'until': {'abs_speed_le': 0.03},
         'timeout': 12, 'label': 'brake'},
        {'land': True, 'retry_for': 5},
        {'wait_until': {'mode': 'IDLE'}, 'timeout': 30},
    ]}


def _config(tmp_path, ramp: float):
    """The prototype's params file with the controllers' ramp (one value of the car's, under
    /**: the supervisor plans within it and the emulated VESCs run it)."""
    sections = load_sections(REPO / 'config' / 'prototype.yaml')
    sections['/**']['vesc.s_pid_ramp_erpms_s'] = ramp
    sections['/**/supervisor'].update(INPUT_TIMEOUTS)
    path = tmp_path / 'ramp.yaml'
    path.write_text(yaml.safe_dump({name: {'ros__parameters': values}
                                    for name, values in sections.items()}))
    return path


@pytest.mark.parametrize('ramp', [FIRMWARE_DEFAULT_RAMP, PROTOTYPE_RAMP])
def test_a_drive_flown_through_can_and_emulated_vescs(tmp_path, ros_env, ramp):
    env = marked_env(ros_env)
    scenario = tmp_path / 'can_loop_short.yaml'
    scenario.write_text(yaml.safe_dump(SCENARIO, sort_keys=False))
    run_dir = tmp_path / 'run'
    res = subprocess.run([executable('scenario'), str(scenario), '--real-time-factor', '1',
                          '--run-dir', str(run_dir), '--bringup-arg',
                          f'config:={_config(tmp_path, ramp)}'],
                         env=env, capture_output=True, text=True, timeout=300)
    log = (run_dir / 'bringup.log').read_text() if (run_dir / 'bringup.log').exists() else ''
    assert res.returncode == 0, res.stderr[-3000:] + log[-4000:]
    assert marked_processes(env) == []
    assert 'can_in_the_loop:=true: lockstep:=false' in log
    assert 'wheel speeds from wheel_rpm/measured (CAN in the loop)' in log
    assert 'with emulated controllers' in log

    bs = read_bag(run_dir / 'bag')
    rows = {r.key: r.run for r in summarize(bs, load_config(None))}
    command, measured = bs.get('rpm_command'), bs.get('rpm_measured')
    odom, status, truth = bs.get('odom'), bs.get('status'), bs.get('gap_truth')
    # the measured speeds came through CAN: STATUS carries whole ERPM, 7 to the rpm (NaN: a
    # controller silent for status_timeout_s, as a starved motor_driver process can be)
    rpm = measured.wheels()
    erpm = np.abs(rpm[np.isfinite(rpm)]) * 7.0
    assert erpm.size > 0.9 * rpm.size and np.allclose(erpm, np.round(erpm), atol=1e-6)
    assert np.nanmax(np.abs(rpm)) > 3000.0
    # and they lifted the car: physics_sim turned its wheels at them, nothing else
    rest = rows['resting_gap_mm'] * 1e-3
    assert truth['heave'].max() > rest + 0.004
    assert odom['vx'].max() >= 0.47 and abs(odom['vx'][-1]) < 0.05
    assert status['mode'][-1] == IDLE and not rows['faults_reported']
    assert rows['touchdown_time_s'] is not None and abs(rows['touchdown_speed_m_s']) < 0.1
    # the supervisor planned within the controllers' ramp (ERPM/s / 7 pole pairs)
    rates = np.abs(np.diff(command.wheels(), axis=0)) / np.diff(command.t)[:, None]
    assert rates.max() <= ramp / 7.0 * 1.001

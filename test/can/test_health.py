"""Health levels and messages of controllers and bus, from plain driver and bus state."""

from collections import Counter

from pmeds_ros.can import vesc
from pmeds_ros.can.bus import BusStats
from pmeds_ros.can.driver import MotorDriverCore
from pmeds_ros.can.health import bus_health, controller_health, ERROR, OK, WARN
from pmeds_ros.conventions import WHEELS


def core_with_status(currents=(1.0, 1.0, 1.0, 1.0), now=1.0):
    core = MotorDriverCore.from_params({})
    core.start(0.0)
    for cid, current in zip((1, 2, 3, 4), currents):
        core.handle_frame(vesc.encode_status(cid, 7000, current, 0.1), now)
        core.handle_frame(vesc.encode_status_4(cid, 40.0, 50.0, 0.5), now)
        core.handle_frame(vesc.encode_status_5(cid, 42, 24.3), now)
    return core


def test_healthy_controllers_are_ok_with_their_values():
    items = controller_health(core_with_status(), BusStats(state='active'), 1.05)
    assert [h.level for h in items] == [OK] * 4
    lf = items[0]
    assert lf.name == 'left_front (VESC 1)' and lf.message == '1000 rpm'
    assert (lf.values['current_a'], lf.values['temp_motor_c'], lf.values['v_in_v'],
            lf.values['status_age_s']) == ('1.0', '50.0', '24.3', '0.050')


def test_silence_overcurrent_and_send_errors_raise_the_level():
    core = core_with_status(currents=(1.0, 65.0, 1.0, 1.0))
    core.wheel_status[3].status_time = 0.5            # right_rear last heard at 0.5 s
    stats = BusStats(state='active', send_errors=Counter({'left_rear': 2}))
    levels = {h.name.split(' ')[0]: (h.level, h.message)
              for h in controller_health(core, stats, 1.05)}
    assert levels['left_front'] == (OK, '1000 rpm')
    assert levels['right_front'] == (WARN, 'current 65.0 A over 60.0 A')
    assert levels['left_rear'] == (WARN, 'frame errors')
    assert levels['right_rear'][0] == ERROR and 'silent for 0.55 s' in levels['right_rear'][1]


def test_never_heard_controller_is_an_error():
    core = MotorDriverCore.from_params({})
    items = controller_health(core, BusStats(state='active'), 5.0)
    assert {h.level for h in items} == {ERROR}
    assert items[0].message == 'no STATUS ever' and items[0].values['measured_rpm'] == 'n/a'


def test_bus_level_follows_state_and_refusals():
    core = core_with_status()
    assert bus_health(core, BusStats(state='active'), 'virtual', 'x').level == OK
    assert bus_health(core, BusStats(state='error_passive'), 'virtual', 'x').level == WARN
    off = bus_health(core, BusStats(state='bus_off', last_error='send: down',
                                    error_classes=Counter({'bus_off': 1})), 'socketcan', 'can0')
    assert off.level == ERROR and 'last error: send: down' in off.message
    assert off.values['error_class.bus_off'] == 1
    core.command([float('nan')] * 4, 0.0)
    refused = bus_health(core, BusStats(state='active'), 'virtual', 'x')
    assert refused.level == WARN and refused.values['refused.nan'] == 1


def test_controller_entries_carry_wheel_and_alarm_for_the_supervisor():
    from pmeds_ros.can.health import alarms_by_wheel
    core = MotorDriverCore.from_params({})
    core.start(0.0)
    core.handle_frame(vesc.encode_status_5(4, 0, 10.0), 0.0)
    items = controller_health(core, BusStats(state='active'), 0.0)
    entries = [{k: str(v) for k, v in h.values.items()} for h in items]
    assert [e['wheel'] for e in entries] == list(WHEELS)
    assert alarms_by_wheel(entries) == ['', '', '', 'input voltage 10.0 V below 18.0 V']
    bus = bus_health(core, BusStats(state='active'), 'virtual', 'x')
    assert alarms_by_wheel([{k: str(v) for k, v in bus.values.items()}]) is None
    assert alarms_by_wheel([{'wheel': 'left_rear'}, {'alarm': 'x'}]) is None   # both needed


def test_every_bus_off_shows_as_error_even_when_restarted_before_the_report():
    # restart-ms 100: the controller is back long before the next 1 Hz diagnostics.
    core = core_with_status()
    reported = None
    for count in (1, 2):
        stats = BusStats(state='active', error_classes=Counter(bus_off=count, restarted=count))
        health = bus_health(core, stats, 'socketcan', 'can0', reported)
        assert health.level == ERROR and 'went bus-off 1 time since the last report' in \
            health.message
        reported = stats
        assert bus_health(core, stats, 'socketcan', 'can0', reported).level == OK   # next one
    still = BusStats(state='bus_off', error_classes=Counter(bus_off=3))
    assert bus_health(core, still, 'socketcan', 'can0', reported).level == ERROR

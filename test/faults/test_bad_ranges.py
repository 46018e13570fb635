"""Bad height readings into gap_estimator: NaN, inf, negative, out of limits, absurd limits.

The test is the four height sensors and the sim clock (100 Hz, a level car at 7 mm); every
other cycle the left-front reading is bad.  Each bad reading is rejected and counted by reason on
``diagnostics``, the estimate stays finite and valid from the other sensors, and the node keeps
publishing a gap per cycle.
"""

from __future__ import annotations

import math
import random

from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Range

from graph_harness import Graph, Observer
from pmeds_ros.conventions import HEIGHT_TOPICS
from pmeds_ros.nodes.common import SENSOR_QOS, stamp_ns

MOUNT_OFFSET_M = 0.02   # config/prototype.yaml sensor.mount_offset_m
GAP_M = 0.007
NOISE_STD_M = 1e-4     # config/prototype.yaml sensor.noise_std_m
MIN_RANGE, MAX_RANGE = 0.002, 0.08
CYCLE_NS = 10_000_000  # 100 Hz
BAD = [   # (range, min_range, max_range, expected reason)
    (math.nan, MIN_RANGE, MAX_RANGE, 'no_reading'),
    (-0.01, MIN_RANGE, MAX_RANGE, 'out_of_range'),
    (0.5, MIN_RANGE, MAX_RANGE, 'out_of_range'),
    (math.inf, MIN_RANGE, MAX_RANGE, 'out_of_range'),
    (-math.inf, MIN_RANGE, MAX_RANGE, 'out_of_range'),
    (0.001, MIN_RANGE, MAX_RANGE, 'out_of_range'),
    # a sensor that declares absurd limits of its own: the reading is still impossible here
    (-0.5, -1.0, 1.0e9, 'outlier'),
]


def test_bad_ranges_are_rejected_counted_and_harmless(ros_env, ros_context, tmp_path):
    # on sim time, with this test as the clock: each cycle's readings are stamped with its
    # instant and the next instant comes only once the node has answered with that cycle's
    # estimate, so no reading is lost or late, whatever the load of the machine
    params = {'gap_estimator': {'use_sim_time': 'true'}}
    with Graph(ros_env, tmp_path, params=params) as g:
        g.start('gap_estimator')
        obs = Observer(ros_context)
        try:
            clock_pub = obs.publisher('clock', Clock)
            pubs = [obs.publisher(t, Range, SENSOR_QOS) for t in HEIGHT_TOPICS]
            assert obs.spin_until(lambda: all(p.get_subscription_count() for p in pubs) and
                                  clock_pub.get_subscription_count(), 30.0), g.logs()
            rng = random.Random(3)
            now_ns = [1_000_000_000]

            def cycle(bad=None, answered: bool = True) -> None:
                now_ns[0] += CYCLE_NS
                stamp = Time(nanoseconds=now_ns[0]).to_msg()
                clock_pub.publish(Clock(clock=stamp))
                for i, pub in enumerate(pubs):
                    # the sensors' own noise: a reading repeated exactly is a stuck sensor
                    r = MOUNT_OFFSET_M + GAP_M + rng.gauss(0.0, NOISE_STD_M)
                    lo, hi = MIN_RANGE, MAX_RANGE
                    if i == 0 and bad is not None:
                        r, lo, hi, _ = bad
                    msg = Range(range=r, min_range=lo, max_range=hi)
                    msg.header.stamp = stamp
                    pub.publish(msg)
                done = obs.spin_until(lambda: (latest := obs.latest('gap')) is not None and
                                      stamp_ns(latest.header.stamp) == now_ns[0],
                                      10.0 if answered else 0.1)
                assert done or not answered, \
                    f'no estimate for the cycle at {now_ns[0] * 1e-9:.2f} s\n{g.logs()}'

            for i in range(120):           # a good start: the filter locks on; diagnostics
                cycle(answered=i >= 5)     # (the first cycle primes the sensors' cycles)
            name = 'gap_estimator: height/left_front'
            assert obs.spin_until(lambda: name in obs.diag, 5.0), g.logs()
            before = {k: int(v) for k, v in obs.diag[name].items() if k.startswith('rejected')}
            first_ns = now_ns[0] + CYCLE_NS
            sent = {}
            for n in range(10):
                for bad in BAD:
                    cycle(bad)
                    cycle()
                    sent[bad[3]] = sent.get(bad[3], 0) + 1
            last_ns = now_ns[0]

            def counted_after_the_bad() -> bool:   # diagnostics stamped after the last bad
                return any(sim * 1e9 > last_ns + 1e3 and any(st.name == name for st in m.status)
                           for _, sim, m in obs.records['diagnostics'])
            # the next diagnostics (1 Hz of sim time): read counts taken before it arrived,
            # a CI run saw 6 of 10 (the tick of the bad cycles' middle)
            for _ in range(400):
                cycle()
                if counted_after_the_bad():
                    break
            assert counted_after_the_bad(), g.logs()
            after = {k: int(v) for k, v in obs.diag[name].items() if k.startswith('rejected')}
            for reason, count in sent.items():
                got = after[f'rejected {reason}'] - before[f'rejected {reason}']
                assert got == count, (reason, count, before, after)
            assert sum(after.values()) - sum(before.values()) == sum(sent.values()), \
                (sent, before, after)

            gaps = [m for _, _, m in obs.since('gap', 0.0)
                    if first_ns <= stamp_ns(m.header.stamp) <= last_ns]
            assert len(gaps) == 2 * len(BAD) * 10, len(gaps)        # one for every cycle
            for msg in gaps:
                values = (msg.left_front, msg.right_front, msg.left_rear, msg.right_rear,
                          msg.heave, msg.pitch, msg.roll)
                assert all(math.isfinite(v) for v in values), msg
                # the bad readings alone never make the estimate invalid: three sensors remain
                assert msg.valid and abs(msg.heave - GAP_M) < 1e-3, msg
            assert g.alive('gap_estimator'), g.logs()
        finally:
            obs.close()

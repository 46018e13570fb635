"""Bad height readings into gap_estimator: NaN, inf, negative, out of limits, absurd limits.

The test is the four height sensors (wall time, 100 Hz, a level car at 7 mm); every other
cycle the left-front reading is bad.  Each bad reading is rejected and counted by reason on
``diagnostics``, the estimate stays finite and valid from the other sensors, and the node keeps
publishing a gap per cycle.
"""

from __future__ import annotations

import math
import random
import time

from sensor_msgs.msg import Range

from graph_harness import Graph, Observer, stamp_s
from pmeds_ros.conventions import HEIGHT_TOPICS
from pmeds_ros.nodes.common import SENSOR_QOS

MOUNT_OFFSET_M = 0.02   # config/prototype.yaml sensor.mount_offset_m
GAP_M = 0.007
NOISE_STD_M = 1e-4     # config/prototype.yaml sensor.noise_std_m
MIN_RANGE, MAX_RANGE = 0.002, 0.08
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
    params = {'gap_estimator': {'use_sim_time': 'false'}}
    with Graph(ros_env, tmp_path, params=params) as g:
        g.start('gap_estimator')
        obs = Observer(ros_context)
        try:
            pubs = [obs.publisher(t, Range, SENSOR_QOS) for t in HEIGHT_TOPICS]
            assert obs.spin_until(lambda: all(p.get_subscription_count() for p in pubs), 30.0), \
                g.logs()
            clock = obs.node.get_clock()
            rng = random.Random(3)

            def cycle(bad=None) -> None:
                stamp = clock.now().to_msg()
                for i, pub in enumerate(pubs):
                    # the sensors' own noise: a reading repeated exactly is a stuck sensor
                    r = MOUNT_OFFSET_M + GAP_M + rng.gauss(0.0, NOISE_STD_M)
                    lo, hi = MIN_RANGE, MAX_RANGE
                    if i == 0 and bad is not None:
                        r, lo, hi, _ = bad
                    msg = Range(range=r, min_range=lo, max_range=hi)
                    msg.header.stamp = stamp
                    pub.publish(msg)
                obs.spin(0.01)

            for _ in range(50):            # a good start: the filter locks on
                cycle()
            name = 'gap_estimator: height/left_front'
            assert obs.spin_until(lambda: name in obs.diag, 5.0), g.logs()
            before = {k: int(v) for k, v in obs.diag[name].items() if k.startswith('rejected')}
            start = time.monotonic()
            sent = {}
            for n in range(10):
                for bad in BAD:
                    cycle(bad)
                    cycle()
                    sent[bad[3]] = sent.get(bad[3], 0) + 1
            obs.spin(1.5)                  # the next diagnostics (1 Hz)
            after = {k: int(v) for k, v in obs.diag[name].items() if k.startswith('rejected')}
            # Sensor data is best effort with a reader queue of 5: on this loaded 2-core
            # machine some readings never reach the node (nothing can count those), and a
            # late one may count as 'stale'.  Never more than sent under a reason; one that
            # were accepted would show in the estimate, which is checked below.
            for reason, count in sent.items():
                got = after[f'rejected {reason}'] - before[f'rejected {reason}']
                assert 0.6 * count <= got <= count, (reason, count, before, after)
            total = sum(after.values()) - sum(before.values())
            assert total >= 0.7 * sum(sent.values()), (sent, before, after)

            gaps = obs.since('gap', start)
            assert len(gaps) >= 0.8 * 2 * len(BAD) * 10, len(gaps)   # late cycles merge
            for _, _, msg in gaps:
                values = (msg.left_front, msg.right_front, msg.left_rear, msg.right_rear,
                          msg.heave, msg.pitch, msg.roll)
                assert all(math.isfinite(v) for v in values), msg
                assert stamp_s(msg) > 0.0
                if msg.valid:
                    assert abs(msg.heave - GAP_M) < 1e-3, msg.heave
            # A stall of this test's publishing for a sensor timeout (25 ms) rightly makes
            # the estimate invalid for a moment; the bad readings alone must not.
            valid = sum(m.valid for _, _, m in gaps)
            assert valid >= 0.9 * len(gaps), f'{valid} of {len(gaps)} valid'
            assert g.alive('gap_estimator'), g.logs()
        finally:
            obs.close()

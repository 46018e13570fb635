"""The recorder killed with SIGKILL: what a bag keeps, with and without splitting.

physics_sim runs as the clock and data source; the recorder records on sim time.
- With ``max_bag_duration`` every finished part is a complete file listed in the bag's
  ``metadata.yaml``: after SIGKILL rosbags reads the bag, every listed part, with the
  message counts the metadata states.  The part being written at the moment of death is left
  in a hidden ``.part_<n>`` folder, not listed.
- Without splitting the only file is the one being written: no ``metadata.yaml``, so
  rosbags' Reader refuses the folder (the recording is lost to rosbag2 tools).
- A restarted recorder records again into a new folder and refuses to reuse the old one.
"""

from __future__ import annotations

import signal
import time

import pytest
from rosbags.rosbag2 import Reader
import yaml

from graph_harness import Graph

SPLIT_S = 1.0


def _recorder_graph(env: dict, tmp_path, bag, split: float) -> Graph:
    params = {'recorder': {'max_bag_duration': f'{split}', 'output': str(bag)}}  # output last
    return Graph(env, tmp_path, real_time_factor=2.0, params=params)


def _count(bag) -> int:
    with Reader(bag) as reader:
        return sum(1 for _ in reader.messages())


def test_sigkill_keeps_every_finished_part_readable(ros_env, tmp_path):
    bag = tmp_path / 'split_bag'
    with _recorder_graph(ros_env, tmp_path, bag, SPLIT_S) as g:
        g.start('physics_sim', 'recorder')
        deadline = time.monotonic() + 120.0
        meta = bag / 'metadata.yaml'
        while True:      # wait for at least three finished parts
            if meta.exists() and len(yaml.safe_load(meta.read_text())[
                    'rosbag2_bagfile_information']['relative_file_paths']) >= 3:
                break
            assert g.alive('recorder') and g.alive('physics_sim'), g.logs()
            assert time.monotonic() < deadline, f'no three finished parts: {g.logs()[-4000:]}'
            time.sleep(0.2)
        g.kill('recorder', signal.SIGKILL)
        assert g.nodes['recorder'].proc.returncode == -signal.SIGKILL

        info = yaml.safe_load(meta.read_text())['rosbag2_bagfile_information']
        parts = info['relative_file_paths']
        assert len(parts) >= 3, info
        with Reader(bag) as reader:
            topics = set(reader.topics)
            total = sum(1 for _ in reader.messages())
            assert reader.message_count == info['message_count']
        assert total == info['message_count'] > 0
        assert {'clock', '/odom', '/sim/gap_truth', '/height/left_front'} & topics
        for part in parts:    # each finished file is a complete bag on its own
            assert (bag / part).stat().st_size > 0
        # the file being written when the recorder died is not part of the bag
        leftovers = sorted(p.name for p in bag.glob('.part_*'))
        assert leftovers, 'the open part should be left behind, unlisted'
        assert all(p not in parts for p in leftovers)

        # restart: the same folder is refused (never overwritten), a new one records
        g.nodes['recorder'].start()
        g.nodes['recorder'].proc.wait(timeout=30)
        assert g.nodes['recorder'].proc.returncode == 1
        assert 'exists already' in g.output('recorder')
        assert _count(bag) == total, 'the old bag was touched'

        after = tmp_path / 'after_restart'
        g.nodes['recorder'].command[-1] = f'output:={after}'
        g.nodes['recorder'].start()
        started = time.monotonic()
        while time.monotonic() < started + 30.0 and not (after / 'metadata.yaml').exists():
            time.sleep(0.2)     # the first finished part: it records
        waited = time.monotonic() - started
        assert g.alive('recorder'), g.logs()
        g.kill('recorder', signal.SIGINT)
        assert g.nodes['recorder'].proc.returncode == 0, g.output('recorder')
        assert _count(after) > 0, f'nothing recorded after {waited:.1f} s:\n{g.logs()}'


def test_sigkill_without_splitting_leaves_no_readable_bag(ros_env, tmp_path):
    bag = tmp_path / 'whole_bag'
    with _recorder_graph(ros_env, tmp_path, bag, 0.0) as g:
        g.start('physics_sim', 'recorder')
        deadline = time.monotonic() + 40.0
        while time.monotonic() < deadline and not (
                bag.exists() and sum(f.stat().st_size for f in bag.iterdir()) > 50_000):
            assert g.alive('recorder'), g.logs()
            time.sleep(0.2)
        g.kill('recorder', signal.SIGKILL)
    files = sorted(p.name for p in bag.iterdir())
    assert not (bag / 'metadata.yaml').exists(), files
    assert any(f.endswith('.mcap') for f in files), files
    with pytest.raises(FileNotFoundError, match='metadata'):
        Reader(bag)

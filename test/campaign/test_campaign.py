"""The ``campaign`` command: a small campaign on a 2-worker LocalCluster, re-run and resumed.

``small.yaml``: 24 short flights (``test/e2e/agree.yaml``, about 4.5 s of sim each): car mass
8.5/9.2/9.9 kg x working rpm 3300/3500, seeds 0 and 1, no fault or the front-left height
sensor dead from a random instant between 1 and 2 s.  Flown on a LocalCluster that loses a
worker mid-campaign, again (nothing to fly, the same table), then killed with SIGKILL after
its first flights (a campaign process and its cluster) and resumed on a scheduler's address:
the same table again.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time
import uuid

import pytest

from pmeds_ros.campaign import run
from pmeds_ros.campaign.cli import main
from pmeds_ros.campaign.run import compare_tables, read_table, TABLE
from pmeds_ros.campaign.spec import CampaignError, load_campaign
from pmeds_ros.flight import fly

HERE = Path(__file__).resolve().parent
SMALL = HERE / 'small.yaml'


def _marked(mark: str) -> list[int]:
    """Return the live processes whose environment carries ``PMEDS_TEST_MARK=mark``."""
    needle, found = f'PMEDS_TEST_MARK={mark}'.encode(), []
    for entry in Path('/proc').iterdir():
        try:
            if entry.name.isdigit() and needle in (entry / 'environ').read_bytes().split(b'\0') \
                    and (entry / 'stat').read_text().rsplit(') ', 1)[1][0] != 'Z':
                found.append(int(entry.name))
        except (OSError, IndexError):
            continue
    return found


def _flown(out: str) -> tuple[int, int]:
    line = next(x for x in out.splitlines() if ' flown, ' in x)
    flown, rest = line.split(' flown, ')
    return int(flown), int(rest.split()[0])


def _kill_a_worker_after(out: Path, rows: int, monkeypatch) -> list[int]:
    """Have the campaign's LocalCluster lose a worker (SIGKILL) once ``rows`` are written."""
    killed: list[int] = []
    make = run._local_cluster

    def cluster(workers: int):
        made = make(workers)

        def kill() -> None:
            deadline = time.monotonic() + 120.0
            while len(read_table(out / TABLE)) < rows and time.monotonic() < deadline:
                time.sleep(0.02)
            process = next(iter(made.workers.values())).process
            if process is not None and process.process is not None:
                killed.append(process.process.pid)
                os.kill(killed[-1], signal.SIGKILL)
        threading.Thread(target=kill, daemon=True).start()
        return made
    monkeypatch.setattr(run, '_local_cluster', cluster)
    return killed


def test_a_killed_campaign_resumes_and_every_run_gives_the_same_table(
        tmp_path, capsys, monkeypatch):
    # the whole campaign on a LocalCluster of two worker processes, one of them lost
    # (SIGKILL) mid-campaign: the scheduler flies its flight again on a worker (the nanny
    # restarts it), no flight is lost
    out_a = tmp_path / 'a'
    killed = _kill_a_worker_after(out_a, 3, monkeypatch)
    code = main([str(SMALL), '--out', str(out_a), '--workers', '2', '--no-progress'])
    assert code == 1, 'flights with a dead sensor fail their criteria'
    assert _flown(capsys.readouterr().out) == (24, 0)
    assert len(killed) == 1
    monkeypatch.undo()
    table = (out_a / TABLE).read_text()
    rows = read_table(out_a / TABLE)
    assert [int(r['index']) for r in rows] == list(range(24))
    for name in ('distributions.png', 'vs_car.mass_kg.png', 'vs_working_rpm.png'):
        assert (out_a / name).stat().st_size > 10_000, name
    # what the table says is the physics: with no fault every flight passes, and a heavier
    # car rises less at the same rpm; the dead sensor faults some flights
    clean = [r for r in rows if r['fault_case'] == 'none']
    assert all(r['passed'] == 'true' and r['faults_reported'] == '0.0' for r in clean)
    for rpm in ('3300.0', '3500.0'):
        gaps = [float(r['max_gap_mm']) for r in clean if r['working_rpm'] == rpm
                and r['seed'] == '0']
        assert gaps == sorted(gaps, reverse=True) and gaps[0] - gaps[-1] > 0.3, gaps
    faulted = [r for r in rows if r['passed'] == 'false']
    assert faulted and all(r['fault_case'] == 'front left sensor dead' and
                           'FAULT' in r['failure'] for r in faulted)
    assert all(1.0 <= float(r['fault_at_s']) <= 2.0 for r in rows if r['fault_at_s'])
    failing = (out_a / 'failing.md').read_text()
    assert failing.count('scenario ') == len(faulted)
    for r in faulted:
        assert f'refly/{r["id"]}.scenario.yaml' in failing
        assert (out_a / 'refly' / f'{r["id"]}.params.yaml').is_file()

    # run again: nothing to fly, the same table
    assert main([str(SMALL), '--out', str(out_a), '--workers', '0', '--no-progress']) == 1
    assert _flown(capsys.readouterr().out) == (0, 24)
    assert (out_a / TABLE).read_text() == table

    # killed (the campaign process and its cluster, SIGKILL) after its first flights ...
    out_b = tmp_path / 'b'
    mark = uuid.uuid4().hex
    proc = subprocess.Popen([sys.executable, '-m', 'pmeds_ros.campaign.cli', str(SMALL),
                             '--out', str(out_b), '--workers', '2', '--no-progress'],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True, env={**os.environ, 'PMEDS_TEST_MARK': mark})
    try:
        deadline = time.monotonic() + 120.0
        while len(read_table(out_b / TABLE)) < 2:
            assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
            assert time.monotonic() < deadline, 'no flight finished in 120 s'
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        proc.stderr.close()
    deadline = time.monotonic() + 10.0
    while _marked(mark) and time.monotonic() < deadline:    # the group's last exits
        time.sleep(0.1)
    assert _marked(mark) == [], 'a worker outlived its campaign'
    kept = len(read_table(out_b / TABLE))
    assert 2 <= kept < 24, kept
    # ... resumes on the cluster of a scheduler's address, flying only what was missing
    cluster = run._local_cluster(2)
    try:
        assert main([str(SMALL), '--out', str(out_b), '--scheduler',
                     cluster.scheduler_address, '--no-progress']) == 1
    finally:
        cluster.close()
    flown, skipped = _flown(capsys.readouterr().out)
    assert skipped == kept and flown == 24 - kept
    # the same as the LocalCluster's that lost a worker: within the tolerances that hold
    # across machines, and on one machine to the bit
    assert compare_tables(read_table(out_b / TABLE), rows) == []
    assert (out_b / TABLE).read_text() == table


def test_a_failing_flights_files_fly_it_again(tmp_path, capsys):
    """The re-fly files (scenario, params) are that flight: in-process to the bit here."""
    campaign = load_campaign(SMALL)
    case = next(c for c in campaign.cases() if c.fault_case != 'none' and c.seed == 1)
    from pmeds_ros.campaign.figures import refly_files
    from pmeds_ros.campaign.run import fly_case, payload
    scenario, params = refly_files(campaign, case, tmp_path)
    again = fly(scenario, config=params)
    assert again.figures == fly_case(payload(campaign, case))['figures']


BAD = [
    ('scenario: nowhere_to_be_found\n', "'nowhere_to_be_found' is neither a file nor a named"),
    ('scenario: paper_closed_loop\nvary: {grid: {car.mass_kgg: [9]}}\n',
     "no node of a flight declares 'car.mass_kgg'"),
    ('scenario: paper_closed_loop\nvary: {grid: {car.mass_kg: [-1.0]}}\n',
     'vary.grid.car.mass_kg: car.mass_kg'),
    ('scenario: paper_closed_loop\nvary: {grid: {working_rpm: {from: 3000, to: 4000}}}\n',
     'expected a list of values or {from, to, num}'),
    ('scenario: paper_closed_loop\nvary: {random: {samples: 3, params: {speed_kp: {beta: 1}}}}\n',
     'vary.random.params.speed_kp: expected one of'),
    ('scenario: paper_closed_loop\nvary: {grid: {"fault.sensor_bias_m[7]": [0.001]}}\n',
     'fault.sensor_bias_m has no element 7'),
    ('scenario: paper_closed_loop\npass: {touchdown_speed: {le: 0.1}}\n',
     "unknown figure 'touchdown_speed'"),
    ('scenario: paper_closed_loop\npass: {touchdown_sink_m_s: {lt: 0.1}}\n', "unknown test 'lt'"),
    ('scenario: paper_closed_loop\nfaults: [{name: x, events: [{at: 1, set: '
     '{fault.motor_failed: [middle]}}]}]\n', "faults[1].events[1].set: fault.motor_failed: "
     "unknown wheel 'middle'"),
    ('scenario: paper_closed_loop\nseeds: -2\n', 'seeds: a count of seeds must be >= 1'),
    ('scenario: paper_closed_loop\nsedes: 2\n', 'unknown keys sedes'),
    ('scenario: [paper_closed_loop\n', 'not valid YAML (line 2, column 1)'),
]


@pytest.mark.parametrize('text, words', BAD)
def test_a_bad_file_is_one_line_and_exit_2(tmp_path, capsys, text, words):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    assert main([str(path), '--out', str(tmp_path / 'out')]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith(f'campaign: {path}: '), err
    assert words in err, err
    assert not (tmp_path / 'out').exists()


def test_a_missing_file_is_one_line_and_exit_2(tmp_path, capsys):
    assert main([str(tmp_path / 'none.yaml')]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'No such file' in err, err


def test_cases_are_the_same_every_time_and_named_by_what_they_fly():
    campaign = load_campaign(SMALL)
    cases = campaign.cases()
    assert len(cases) == 24 and len({c.id for c in cases}) == 24
    assert cases == load_campaign(SMALL).cases()
    assert {type(c.params['working_rpm']) for c in cases} == {float}   # as the node types it
    with pytest.raises(CampaignError, match='working_rpm is a number'):
        from pmeds_ros.campaign.spec import coerce
        coerce('here', 'working_rpm', 'fast', campaign.base_values)

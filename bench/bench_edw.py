"""Print EDW model speed and our figures beside the paper's.

Run from the repository root: ``PYTHONPATH=. .venv/bin/python bench/bench_edw.py``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from pmeds_ros.edw.model import MODELS, make_edw_model
from pmeds_ros.edw.power import efficiency_at
from pmeds_ros.paper import calibration as cal
from pmeds_ros.params import load_params_file

CONFIG = Path(__file__).resolve().parents[1] / 'config'


def time_forces(model, shape=(1000, 4), repeat=50) -> float:
    """Return microseconds per forces() call on a batch of the given shape."""
    rng = np.random.default_rng(0)
    args = (rng.uniform(-6000, 6000, shape), rng.uniform(-2, 2, shape),
            rng.uniform(-0.2, 0.2, shape), rng.uniform(0.005, 0.015, shape))
    model.forces(*args)
    start = time.perf_counter()
    for _ in range(repeat):
        model.forces(*args)
    return (time.perf_counter() - start) / repeat * 1e6


def main() -> None:
    """Print the benchmark and the figure tables."""
    proto = load_params_file(CONFIG / 'prototype.yaml')
    full = load_params_file(CONFIG / 'full_size.yaml')
    print('forces() on 1000 cars x 4 wheels (numpy):')
    for name in MODELS:
        model = make_edw_model({**proto, 'edw.out_of_domain': 'warn'}, name)
        us = time_forces(model)
        one = time_forces(model, (4,), 2000)
        print(f'  {name:13s} {us:8.0f} us/batch ({us / 4000:.3f} us/wheel), '
              f'{one:6.1f} us for one car')
    print(f'\nprototype, config model {proto["edw.model"]} (the others use its calibration):')
    print(f'  {"figure":26s} {"paper":>9s}' + ''.join(f' {m:>13s}' for m in MODELS[1:]))
    figures = {m: cal.prototype_figures(make_edw_model(proto, m)) for m in MODELS[1:]}
    for name, target, _ in cal.PROTOTYPE_TARGETS:
        ours = ''.join(f' {figures[m][name]:13.3f}' for m in MODELS[1:])
        print(f'  {name:26s} {target:9.3f}{ours}')
    model = make_edw_model(proto)
    speeds = np.array([0.0, 15.0])
    paper_eta, im_eta = efficiency_at(model, speeds)
    rest_4500 = efficiency_at(model, 0.0, relative_rpm=4500.0)[0]
    print('  EDW efficiency, 10 mm gap (paper eq. 1-2 definition / induction-machine):')
    print(f'    0 m/s  (3500 rpm)       paper 0.595   ours {paper_eta[0]:.3f} / '
          f'{im_eta[0]:.3f}')
    print(f'    15 m/s (hover slip held) paper 0.829   ours {paper_eta[1]:.3f} / '
          f'{im_eta[1]:.3f}')
    print(f'    4500 rpm at rest        paper >0.80   ours {float(rest_4500):.3f}')
    print(f'\nfull size, model {full["edw.model"]}:')
    got = cal.full_size_figures(make_edw_model(full))
    for name, target, _ in cal.FULL_SIZE_TARGETS:
        print(f'  {name:26s} target {target:8.3f}   ours {got[name]:8.3f}')
    fmodel = make_edw_model(full)
    rpm, gap = np.meshgrid(np.linspace(500, 6000, 111), np.linspace(0.0, 0.040, 41))
    print(f'  min lift over gap <= 40 mm, rpm >= 500: '
          f'{fmodel.forces(rpm, 0, 0, gap).lift_n.min() / 1e3:.2f} kN (paper: > 10 kN)')
    peak_rpm, peak = cal.thrust_peak_rpm(fmodel, 0.040)
    print(f'  thrust peak at 40 mm: {peak / 1e3:.2f} kN at {peak_rpm:.0f} rpm '
          f'(paper: 3.7 kN); plate thickness needed {full["plate.thickness_m"] * 1e3:.0f} mm')


if __name__ == '__main__':
    main()

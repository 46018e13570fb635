"""The prototype's calibrated EDW values: the defaults of their ``edw.*`` parameters.

Written, with the calibrated block of ``config/prototype.yaml``, by
``python -m pmeds_ros.paper.calibration``; do not edit by hand.
"""

PROTOTYPE_CALIBRATED = {
    'edw.calibrated_model': 'thin_sheet',
    'edw.f0_n': 123.80931,
    'edw.slip_scale': 0.84119974,
    'edw.decay_factor': 0.7516846,
    'edw.slip_radius_m': 0.043218988,
}

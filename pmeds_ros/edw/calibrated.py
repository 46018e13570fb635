"""The prototype's calibrated EDW values: the defaults of their ``edw.*`` parameters.

Written, with the calibrated block of ``config/prototype.yaml``, by
``python -m pmeds_ros.paper.calibration``; do not edit by hand.
"""

PROTOTYPE_CALIBRATED = {
    'edw.calibrated_model': 'thin_sheet',
    'edw.f0_n': 123.78661,
    'edw.slip_scale': 0.84112397,
    'edw.decay_factor': 0.75158188,
    'edw.slip_radius_m': 0.043217025,
}

"""The paper's open-loop schedules, the calibration to its figures, and their checks."""

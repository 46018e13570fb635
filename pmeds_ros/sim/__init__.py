"""What physics_sim does around the car: pacing, lockstep, command gate, faults, reports."""

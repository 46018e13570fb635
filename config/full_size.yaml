# pmeds_ros parameters of the full-size car (paper Table 2, Section 4.5).
# Table 2 prints the radii swapped: inner 260 mm, outer 400 mm.
/**:
  ros__parameters:
    car.mass_kg: 2540.0
    car.wheelbase_m: 2.92
    car.track_m: 1.64
    car.resting_gap_m: 0.020       # our choice: the paper gives no resting gap for this car
    edw.model: finite_plate        # polynomial | thin_sheet | finite_plate
    edw.pole_pairs: 4
    edw.remanence_t: 1.42          # not in Table 2: the prototype's N35 assumed
    edw.inner_radius_m: 0.260
    edw.outer_radius_m: 0.400
    edw.width_m: 0.280
    edw.lateral_slip_ratio: 1.1    # ~ pi R_o / (P W): not in the paper
    edw.out_of_domain: warn
    plate.conductivity_s_per_m: 38000000.0
    plate.width_m: 0.800           # our choice: wider than the 280 mm wheel
    # BEGIN calibrated by python -m pmeds_ros.physics.calibration
    edw.calibrated_model: finite_plate
    edw.f0_n: 24807.072
    plate.thickness_m: 0.14010059
    edw.slip_scale: 0.84112397
    edw.decay_factor: 0.75158188
    edw.slip_radius_m: 0.33956234
    # END calibrated
    # Car dynamics (pmeds_ros.physics.car, motor, sensors); our estimates, not the paper's.
    car.cg_height_m: 0.5
    car.inertia_xx_kg_m2: 700.0
    car.inertia_yy_kg_m2: 2600.0
    car.inertia_zz_kg_m2: 2900.0
    car.heave_damping_ns_m: 600.0  # EDS is nearly undamped: zeta ~ 0.008 at 2.4 Hz
    car.aux_x_m: 1.2
    car.aux_y_m: 0.7
    car.aux_stiffness_n_m: 2.0e+5   # a car tyre
    car.aux_damping_ns_m: 1.6e+4
    car.aux_rolling_friction: 0.012
    car.aux_lateral_friction: 0.9
    car.aux_friction_speed_m_s: 0.05
    car.physics_rate_hz: 1000.0
    motor.rotor_inertia_kg_m2: 70.0
    motor.torque_limit_nm: 3000.0
    motor.rpm_limit: 6000.0
    motor.speed_kp_nm_s: 9000.0
    motor.speed_ki_nm: 2.5e+5
    motor.friction_nm_s: 0.05
    motor.release_below_rpm: 0.0
    sensor.rate_hz: 200.0
    sensor.x_m: [1.46, 1.46, -1.46, -1.46]
    sensor.y_m: [0.82, -0.82, 0.82, -0.82]
    sensor.mount_offset_m: [0.1, 0.1, 0.1, 0.1]
    sensor.noise_std_m: 1.0e-4
    sensor.outlier_probability: 0.002
    sensor.outlier_magnitude_m: 0.003
    sensor.dropout_probability: 0.0
    sensor.bias_m: 0.0
    sensor.min_range_m: 0.005
    sensor.max_range_m: 0.5
    sensor.field_of_view_rad: 0.05

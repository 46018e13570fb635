# pmeds_ros parameters of the 1:50 prototype (paper Table 1, Section 4).
# ROS 2 params-file format: values shared by every node of the car live under /**.
/**:
  ros__parameters:
    car.mass_kg: 9.2
    # The paper gives no wheelbase or track for the prototype: plausible values for a car
    # carrying four 100 mm EDWs over two 100 mm wide plate strips (our choice, not the paper's).
    car.wheelbase_m: 0.40
    car.track_m: 0.26
    car.resting_gap_m: 0.005
    # thin_sheet fits the paper best (see calibration.py); finite_plate | polynomial also work
    edw.model: thin_sheet
    edw.pole_pairs: 4
    edw.remanence_t: 1.42          # N35 (paper's value)
    edw.inner_radius_m: 0.034
    edw.outer_radius_m: 0.050
    edw.width_m: 0.035
    edw.lateral_slip_ratio: 1.1    # ~ pi R_o / (P W): not in the paper
    edw.out_of_domain: warn        # polynomial model outside 0-6000 rpm, 5-15 mm: warn | raise
    plate.thickness_m: 0.010
    plate.conductivity_s_per_m: 38000000.0
    plate.width_m: 0.100
    # The values below belong to one model: after switching edw.model, refit with
    # python -m pmeds_ros.physics.calibration --model <model>
    # They are fitted flying the full car (its car.* / motor.* values below): refit after
    # changing those too; the open-loop stop of schedule 4.3 is sensitive to them.
    # BEGIN calibrated by python -m pmeds_ros.physics.calibration
    edw.calibrated_model: thin_sheet
    edw.f0_n: 123.78661
    edw.slip_scale: 0.84112397
    edw.decay_factor: 0.75158188
    edw.slip_radius_m: 0.043217025
    # END calibrated
    # Car dynamics (pmeds_ros.physics.car, motor, sensors); our estimates, not the paper's:
    # 4 rings of ~1.1 kg NdFeB at the wheel stations, a 0.5 x 0.3 m chassis for the rest.
    car.cg_height_m: 0.05
    car.inertia_xx_kg_m2: 0.12
    car.inertia_yy_kg_m2: 0.28
    car.inertia_zz_kg_m2: 0.38
    car.heave_damping_ns_m: 5.0    # EDS is nearly undamped: zeta ~ 0.007 at 6 Hz
    car.aux_x_m: 0.15
    car.aux_y_m: 0.10
    car.aux_stiffness_n_m: 2.0e+5
    car.aux_damping_ns_m: 950.0
    car.aux_rolling_friction: 0.02
    car.aux_lateral_friction: 0.8
    car.aux_friction_speed_m_s: 0.05
    car.physics_rate_hz: 1000.0
    motor.rotor_inertia_kg_m2: 2.5e-3   # ring (1.1 kg, R_i 34 / R_o 50 mm) + outer rotor
    motor.torque_limit_nm: 2.0
    motor.rpm_limit: 6000.0
    motor.speed_kp_nm_s: 0.3
    motor.speed_ki_nm: 8.0
    motor.friction_nm_s: 1.0e-5
    motor.release_below_rpm: 0.0
    sensor.rate_hz: 200.0
    sensor.x_m: [0.2, 0.2, -0.2, -0.2]
    sensor.y_m: [0.13, -0.13, 0.13, -0.13]
    sensor.mount_offset_m: [0.02, 0.02, 0.02, 0.02]
    sensor.noise_std_m: 1.0e-4
    sensor.outlier_probability: 0.002
    sensor.outlier_magnitude_m: 0.003
    sensor.dropout_probability: 0.0
    sensor.bias_m: 0.0
    sensor.min_range_m: 0.002
    sensor.max_range_m: 0.08
    sensor.field_of_view_rad: 0.05

# pmeds_ros parameters of the full-size car (paper Table 2, Section 4.5).
# Table 2 prints the radii swapped: inner 260 mm, outer 400 mm.  Laid out from the code's specs
# by python -m pmeds_ros.tools.params_file config/full_size.yaml, which keeps the values, this
# header and the notes after a value.  Node sections first, the car's shared /** last (see
# prototype.yaml: a -p on the command line then still overrides a node's value).
# The car dynamics (car.*, motor.*) are our estimates, not the paper's.
/**/supervisor:
  ros__parameters:
    # cmd_vel is geometry_msgs/TwistStamped (twist_mux, ros2_controllers) instead of Twist
    use_stamped_twist: false
    # rate of the control step and of wheel_rpm/command, Hz
    rate_hz: 200.0
    # supervisor/status rate besides every change, Hz
    status_rate_hz: 10.0
    # diagnostics rate, Hz
    diagnostics_rate_hz: 1.0
    # on sim time: wall seconds the step of an instant waits for the gap estimate of that
    # instant (lockstep, docs/lockstep.md); after one wait gives up, none until the estimate
    # is back; 0: never wait.  Keep it below physics_sim's lockstep_timeout_s, so that a step
    # without its estimate still answers the world in time.  On the wall clock the step never
    # waits
    lockstep_gap_wait_s: 0.25
    # hover rpm magnitude of every wheel (paper: 3500)
    working_rpm: 150.0  # lift saturates by ~100 rpm; 3.7 N/rpm of thrust here (0.5 at 600)
    # no command ever exceeds this magnitude, rpm
    rpm_max: 2000.0  # a 10 m/s cruise needs < 500 rpm
    # largest change of a command, rpm/s (motor torque limit); never more than the
    # controllers' ramp, vesc.s_pid_ramp_erpms_s / motor_pole_pairs
    slew_rpm_per_s: 200.0  # 3000 N m / 70 kg m^2 ~ 400 rpm/s unloaded, ~180 near the thrust peak
    # pole pairs of the wheel motors (ERPM = rpm x pole pairs; keep it equal to
    # motor_driver's wheels.*.motor_pole_pairs)
    motor_pole_pairs: 7
    # rpm ramp rate from rest to the working rpm
    liftoff_ramp_rpm_per_s: 60.0  # the gap rises 44 mm between 3 and 55 rpm
    # rpm ramp-down rate while landing
    landing_ramp_rpm_per_s: 60.0  # tyres touch at 13 mm/s
    # rpm ramp-down rate of the landing after a wheel stops following its command
    fault_ramp_rpm_per_s: 150.0  # working rpm to 0 in ~1 s
    # longest age of a measured rpm (its header stamp to now) over which a stuck wheel's
    # decay is carried forward before the others follow it, s (0: follow the measurement as
    # it is)
    stuck_lead_max_s: 0.1
    # for stuck_follow_max_s after a wheel is found stuck, the others descend no more than
    # this |slip| below it (they wait for a coasting wheel), rpm
    stuck_follow_band_rpm: 10.0  # 200 rpm would exceed the working rpm
    # longest wait of the descent for a stuck wheel above the others (a wheel stuck spinning,
    # or read high, is not waited for longer), s
    stuck_follow_max_s: 4.0
    # with one wheel stuck, the healthy wheel at its end (front or rear) rises in |slip|
    # while the car would otherwise get faster than at the fault, by up to this times the
    # other end's lag behind the stuck wheel; 0: it stays with the other end
    stuck_partner_lag_ratio: 1.0
    # by this rpm the gap must have risen, else FAULT
    liftoff_check_rpm: 100.0  # below the working rpm
    # rise above the resting gap that proves lift-off
    liftoff_min_rise_m: 0.001
    # lift-off and descent hold speed and damp the chassis above this rpm; below it every
    # wheel runs at the same slip, re-synchronised to the measured speed (keep it well above
    # the thrust peak, ~800 rpm for the calibrated prototype)
    closed_loop_min_rpm: 50.0  # ~3x the 16 rpm thrust peak
    # longest lift-off before FAULT
    liftoff_timeout_s: 20.0
    # every wheel keeps a slip rpm whose lift at the low gap carries this multiple of its
    # weight share
    lift_margin: 1.2
    # the low gap of the lift margin: resting gap plus this
    low_gap_margin_m: 0.002
    # largest target speed magnitude, m/s
    max_speed_m_s: 12.0
    # largest target yaw rate magnitude, rad/s
    max_yaw_rate_rad_s: 0.5  # 1 rad/s at 10 m/s is 10 m/s^2 sideways
    # Twists faster than this are ignored as absurd, not clipped
    absurd_speed_m_s: 20.0
    # Twists turning faster than this are ignored
    absurd_yaw_rate_rad_s: 20.0
    # target acceleration limit while speeding up, m/s^2
    accel_max_m_s2: 1.0  # ~2.5 kN of net thrust for 2540 kg
    # target deceleration limit while braking, m/s^2
    decel_max_m_s2: 1.0
    # deceleration of the braking that precedes a fault landing
    fault_decel_m_s2: 0.8
    # longest braking before a landing or fault landing descends anyway, s
    brake_timeout_s: 25.0  # braking from 10-12 m/s takes 15-18 s
    # target jerk limit while speeding up, m/s^3
    jerk_max_m_s3: 0.25  # a change of net thrust pitches the car through the 4 x 70 kg m^2 rotors
    # target jerk limit while braking, m/s^3
    brake_jerk_max_m_s3: 0.25
    # target jerk limit while a goal below the target speed ends its rise (acceleration 0.4
    # m/s^2 to 0 in one pitch period), m/s^3
    stop_jerk_max_m_s3: 2.4
    # target yaw acceleration limit, rad/s^2
    yaw_accel_max_rad_s2: 0.5
    # target yaw jerk limit, rad/s^3
    yaw_jerk_max_rad_s3: 1.0
    # the shaped speed target is never further than this from the measured speed: a target
    # the thrust cannot reach (in a turn) is not chased, and the speed integral sees no
    # larger error, m/s
    speed_lead_max_m_s: 0.1
    # the shaped yaw-rate target is never further than this from the measured yaw rate (as
    # speed_lead_max_m_s), rad/s
    yaw_lead_max_rad_s: 0.1
    # speed x yaw rate^2 the thrust holds in a steady turn (the car slides sideways until the
    # small lateral EDW force carries the turn): the speed target is kept below this / yaw
    # rate^2; python -m pmeds_ros.tools.envelope computes it from the force model, m/s^3 (0:
    # no limit)
    envelope_speed_yaw2_m_s3: 0.18
    # while a goal lowers the speed (or yaw rate) magnitude, the loop integral's push along
    # the motion decays with this time constant, s (0: at once)
    brake_release_s: 0.5
    # when a goal below the target speed ends its rise, for this long the speed loop asks for
    # no thrust (its feedforward, proportional and integral terms held) and the target
    # follows the car; braking starts from there, s (0: off)
    stop_hold_s: 0.3
    # below this speed the car counts as stopped, m/s
    stop_speed_m_s: 0.02
    # speed loop: wanted acceleration per speed error, 1/s
    speed_kp: 0.3  # 1.0 excites pitch (17 mrad, tyres touch)
    # speed loop integral gain, 1/s^2
    speed_ki: 0.0  # no drag to integrate out; a wound-up integral left a 0.1 m/s creep
    # yaw loop: wanted yaw acceleration per yaw-rate error, 1/s
    yaw_kp: 4.0
    # yaw loop integral gain, 1/s^2
    yaw_ki: 2.0
    # yaw inertia used by the yaw loop, kg m^2
    yaw_inertia_kg_m2: 2900.0  # car.inertia_zz_kg_m2
    # bound on each loop integral, as an acceleration
    integral_limit_m_s2: 1.0
    # added heave damping: lift per heave rate, N s/m
    heave_damping_n_s_m: 12000.0  # scaled by mass and rpm; the motors cannot follow 2 Hz: no effect
    # added pitch damping, N m s/rad
    pitch_damping_n_m_s: 20000.0
    # added roll damping, N m s/rad
    roll_damping_n_m_s: 0.0  # the estimated roll rate (1.5 mrad/s of noise) at 5000 asked 8 N m and took thrust from the speed loop: 13.7 m/s
    # clip of the heave damping request, N (what the motors can follow at the ~6.7 Hz heave
    # mode)
    heave_damping_max_n: 60.0
    # clip of the pitch and roll damping requests, N m
    attitude_damping_max_n_m: 50.0
    # no damping on a gap estimate older than this, s: its rates may have changed sign since
    # (a quarter period of the 5.5-6.3 Hz chassis modes is 40-46 ms)
    damping_age_max_s: 0.08  # a quarter period of the 2.0-2.8 Hz chassis modes is 90-125 ms
    # heave damping is withheld while a measured rpm is this far from its command, rpm: a
    # collective rpm change pitches the chassis by the motor reaction torques, which cancel
    # front against rear only while all four motors follow
    damping_rpm_error_max: 15.0
    # time constant of the gaps the force model is evaluated at: the allocation ignores the
    # fast heave/pitch ripple of thrust, damping acts on rates, s
    gap_filter_s: 0.5
    # allocation weight of the lift row, 1/N
    weight_lift: 0.037  # forces 271x the prototype's
    # allocation weight of the thrust row, 1/N
    weight_thrust: 0.037
    # allocation weight of the yaw-moment row, 1/(N m)
    weight_yaw: 40.0
    # allocation weight of the pitch-moment row, 1/(N m)
    weight_pitch: 0.001  # scaled by force and lever arm
    # allocation weight of the roll-moment row, 1/(N m)
    weight_roll: 20.0
    # allocation pull toward the re-synchronised rpm, per rpm
    regularisation_per_rpm: 0.001
    # allocation pull toward the last command, per rpm
    rate_weight_per_rpm: 0.0
    # allocation pull of the signed rpm sum (front/rear thrust difference) toward its last
    # value, per rpm: changing it pitches the chassis through all four motors reaction
    # torques at once
    sum_rate_weight_per_rpm: 0.6  # the damper against the rotors' reaction torque
    # stale cmd_vel: target speed and yaw rate fall to zero
    cmd_vel_timeout_s: 0.5
    # stale gap estimate while levitating: FAULT
    gap_timeout_s: 0.25
    # an invalid gap estimate lasting this long: FAULT (the last good gaps are used
    # meanwhile, without damping), s
    gap_invalid_time_s: 0.1
    # stale odometry while levitating: FAULT
    odom_timeout_s: 0.3
    # stale measured rpm while spinning: FAULT
    rpm_timeout_s: 0.25
    # FAULT when a measured rpm stays this far from its command for rpm_error_time_s, rpm
    rpm_error_max: 40.0  # finds a dead motor in 0.7 s
    # how long an rpm error may last before FAULT, s
    rpm_error_time_s: 0.2
    # in flight (HOVER, DRIVE), FAULT when a measured rpm stays this far outside every
    # command of the rpm_lag_window_s before it was measured, for rpm_lag_time_s: a wheel
    # falling behind is found in ~0.1 s, rpm
    rpm_lag_max: 20.0  # half of rpm_error_max
    # how long an rpm lag may last before FAULT, s
    rpm_lag_time_s: 0.05
    # in flight, FAULT when a measured rpm this far outside the commands of the
    # rpm_lag_window_s before it moves further away from them (at rpm_fall_rate_rpm_per_s or
    # faster) for rpm_fall_time_s; a motor merely late moves toward them, rpm
    rpm_fall_max: 5.0  # a quarter of rpm_lag_max
    # how fast a wheel moving away from its commands counts as falling away, rpm/s
    rpm_fall_rate_rpm_per_s: 50.0  # a quarter of slew_rpm_per_s
    # how long a wheel may fall away before FAULT, s
    rpm_fall_time_s: 0.02
    # the commands of this long before a measurement count as what the motor may still be
    # following (DDS, CAN, a graph lagging up to physics_sim's 0.1 s), s
    rpm_lag_window_s: 0.15
    # all measured rpm below this: wheels count as stopped
    idle_rpm: 5.0  # below the airborne rpm (55)

/**/gap_estimator:
  ros__parameters:
    # Chassis motion model: lightly damped modes about moving levels, or generic constant
    # acceleration
    estimator.process_model: oscillator
    # Natural frequency of the heave mode (oscillator model); 0: from the EDW force model,
    # hovering at estimator.hover_rpm
    estimator.heave_frequency_hz: 0.0
    # Wheel speed magnitude of the hover the heave frequency is taken at (rpm)
    estimator.hover_rpm: 150.0  # the supervisor's working_rpm
    # Natural frequency of the pitch mode (oscillator model); 0: from the heave frequency,
    # mass and pitch inertia, the wheels sharing the weight
    estimator.pitch_frequency_hz: 0.0
    # Natural frequency of the roll mode (oscillator model); 0: from the heave frequency,
    # mass and roll inertia
    estimator.roll_frequency_hz: 0.0
    # Damping ratio of the three modes (oscillator model)
    estimator.damping_ratio: 0.05
    # Oscillator model: spectral density of the unmodelled acceleration of a wheel's gap
    # (m^2/s^3); pitch and roll get the same at the wheels
    estimator.acc_psd: 0.0003
    # Oscillator model: spectral density of the rate of the levels the modes swing about
    # (m^2/s); larger follows rpm changes faster
    estimator.level_psd: 1.0e-08
    # Constant-acceleration model: spectral density of the jerk of a wheel's gap (m^2/s^5);
    # larger follows faster and filters less
    estimator.jerk_psd: 10.0
    # A reading whose innovation exceeds this many standard deviations is an outlier
    estimator.gate_sigma: 5.0
    # A sensor without an accepted reading for this long counts as lost (s)
    estimator.sensor_timeout_s: 0.025
    # A reading older than what the filter already used by up to this is still fused, at its
    # own time through the process model (DDS delivers the four topics late, in bursts, out
    # of order); older ones are rejected as stale (s)
    estimator.late_window_s: 0.05
    # How far the newest reading's stamp may trail the node clock before the sensors count as
    # silent on that clock (a late executor or DDS delivery is not a lost sensor; one sensor
    # lost among flowing ones is judged on the readings' own time) (s)
    estimator.max_delivery_delay_s: 0.15
    # Restart the filter from the readings after this many successive updates in which two or
    # more sensors failed the gate (the motion left the model)
    estimator.reset_after_updates: 3
    # A sensor repeating the very same reading this many times is stuck and its readings are
    # rejected until they change (0: never; a noisy sensor never repeats itself exactly)
    estimator.stuck_after_repeats: 20
    # Updates after a (re)start before the estimate is reported valid
    estimator.settle_updates: 10

/**/physics_sim:
  ros__parameters:
    # clock messages per sim second (at most one per physics step); at least the rate of the
    # fastest timer of any use_sim_time node, whose periods should be multiples of its period
    clock_rate_hz: 200.0
    # odom rate (Hz of sim time)
    odom_rate_hz: 100.0
    # sim/gap_truth rate (Hz of sim time)
    gap_truth_rate_hz: 100.0
    # wheel_rpm/measured rate (Hz of sim time)
    measured_rate_hz: 100.0
    # joint_states rate (Hz of sim time)
    joint_states_rate_hz: 100.0
    # wall seconds between diagnostics
    diagnostics_period_s: 0.5
    # sim seconds without a valid wheel_rpm/command after which the motors time out, as a
    # VESC does
    command_timeout_s: 0.5
    # what timed-out motors do: brake to 0 rpm or coast
    timeout_action: brake
    # sim seconds between two pacing ticks (commands are taken between ticks); the wall
    # period, this / real_time_factor, is kept within 1-20 ms
    tick_sim_period_s: 0.005
    # wall seconds a lockstep participant may take to answer an instant before the world goes
    # on without it (counted and reported on diagnostics; it joins again by answering)
    lockstep_timeout_s: 2.0
    # wall seconds to wait for the READY of lockstep_wait_for before the world starts without
    # the missing ones
    lockstep_start_timeout_s: 60.0
    # wall seconds the simulation may fall behind its factor before the backlog is dropped
    # (free-running: an overrun is counted; in lockstep the graph set the pace)
    max_lag_s: 0.02
    # Options of a run, given on the command line (-p) or as bringup arguments, not here:
    # real_time_factor, seed, lockstep, lockstep_wait_for, can_in_the_loop

/**/motor_driver:
  ros__parameters:
    # Hz of the diagnostics message
    diagnostics_rate_hz: 1.0
    # s between autostart attempts while the bus cannot be opened (e.g. can0 not up yet); 0:
    # exit with an error instead
    configure_retry_period_s: 2.0
    # bit/s for interfaces that set it themselves; on socketcan set it with `ip link set can0
    # type can bitrate 500000` (VESC default 500 kbit/s)
    bitrate: 500000
    # first wait (s) after a failed send
    send_backoff_min_s: 0.01
    # longest wait (s) between send retries
    send_backoff_max_s: 0.5
    # consecutive failed sends after which the bus is closed and reopened
    reopen_after_failures: 20
    # frames sent but not yet seen on the wire (their echo) at which new frames are held and
    # dropped instead of queued behind them: a bus that stops transmitting (nothing ACKs)
    # then replays at most these when it comes back, not a queue of stale commands; 4 is one
    # command period of the four controllers; 0: off
    max_frames_in_flight: 4
    # Hz at which every controller gets a frame; keep it >= 50 Hz so the VESC command timeout
    # (0.5-1 s) never trips
    command_rate_hz: 100.0
    # s without a valid wheel_rpm/command before the wheels ramp down
    command_timeout_s: 0.5
    # rpm/s at which every |wheel rpm| falls after a command timeout
    ramp_down_rpm_per_s: 1000.0
    # ERPM below which the VESC speed loop stops regulating and brakes a running motor with
    # duty 0, up to its current limit (its s_pid_min_erpm); below it the driver sends
    # SET_CURRENT_BRAKE at the wheel's brake_current instead of SET_RPM
    speed_loop_min_erpm: 50.0  # the controllers' vesc.s_pid_min_erpm below
    # s without STATUS from a controller before it is reported silent
    status_timeout_s: 0.2
    # our own CAN id, to which the controllers answer PING
    host_id: 254
    # controller input voltage (STATUS_5) below which its wheel is in alarm and published as
    # NaN (the supervisor faults and lands), V; the firmware itself only stops at l_min_vin
    # (8 V) and cuts current from l_battery_cut_start (10 V)
    alarm.v_in_min_v: 18.0
    # controller input voltage above which its wheel is in alarm (NaN), V
    alarm.v_in_max_v: 30.0
    # FET temperature (STATUS_4) above which its wheel is in alarm (NaN), deg C; the firmware
    # derates the current from l_temp_fet_start (85) to 0 at l_temp_fet_end (100)
    alarm.temp_fet_max_c: 85.0
    # motor temperature (STATUS_4) above which its wheel is in alarm (NaN), deg C; the
    # firmware derates from l_temp_motor_start (85)
    alarm.temp_motor_max_c: 85.0
    # |measured - set-point| (rpm) a wheel commanded by SET_RPM may keep for
    # alarm.rpm_error_time_s while its STATUS comes (the set-point as the firmware ramps it);
    # named on diagnostics
    alarm.rpm_error_max: 400.0
    # s a wheel may stay alarm.rpm_error_max from its set-point
    alarm.rpm_error_time_s: 0.2
    # VESC sp_pid_loop_rate_hz: rate of the speed PID, Hz
    vesc.sp_pid_loop_rate_hz: 1000.0
    # VESC l_min_vin: input voltage below which the motor is stopped (under-voltage fault), V
    vesc.l_min_vin: 8.0
    # VESC l_max_vin: input voltage above which the motor is stopped (over-voltage fault), V
    vesc.l_max_vin: 57.0
    # VESC l_battery_cut_start: input voltage where the battery current starts being cut, V
    vesc.l_battery_cut_start: 10.0
    # VESC l_battery_cut_end: input voltage where the battery current is cut to 0, V
    vesc.l_battery_cut_end: 8.0
    # VESC l_temp_fet_start: FET temperature where current derating starts, deg C
    vesc.l_temp_fet_start: 85.0
    # VESC l_temp_fet_end: FET temperature of a fault stop (no current), deg C
    vesc.l_temp_fet_end: 100.0
    # VESC l_temp_motor_start: motor temperature where current derating starts, deg C
    vesc.l_temp_motor_start: 85.0
    # VESC l_temp_motor_end: motor temperature of a fault stop (no current), deg C
    vesc.l_temp_motor_end: 100.0
    # VESC cc_min_current: current below which the modulation stops (the motor coasts), A
    vesc.cc_min_current: 0.05
    # VESC timeout_msec: ms without a command before the timeout brake current applies (0:
    # off) (firmware default 1000)
    vesc.timeout_msec: 500.0
    # VESC timeout_brake_current: brake current applied on a command timeout, A (0: coast)
    # (firmware default 0)
    vesc.timeout_brake_current: 5.0
    # VESC CAN id (App Settings > General > VESC ID) of the left_front motor
    wheels.left_front.controller_id: 1
    # +1 or -1: sign that maps the left_front wheel rpm onto its motor's own sense
    wheels.left_front.direction: 1
    # motor pole pairs of the left_front motor (ERPM = rpm x pole pairs; 14 poles = 7)
    wheels.left_front.motor_pole_pairs: 7
    # largest |rpm| the left_front wheel may be commanded (paper range 0-6000 rpm)
    wheels.left_front.rpm_limit: 6000.0
    # motor current (A) above which the left_front motor is reported overloaded; set the VESC
    # Motor Current Max to the same value
    wheels.left_front.current_limit: 20.0
    # brake current (A) of SET_CURRENT_BRAKE for the left_front motor
    wheels.left_front.brake_current: 5.0
    # VESC CAN id (App Settings > General > VESC ID) of the right_front motor
    wheels.right_front.controller_id: 2
    # +1 or -1: sign that maps the right_front wheel rpm onto its motor's own sense
    wheels.right_front.direction: -1
    # motor pole pairs of the right_front motor (ERPM = rpm x pole pairs; 14 poles = 7)
    wheels.right_front.motor_pole_pairs: 7
    # largest |rpm| the right_front wheel may be commanded (paper range 0-6000 rpm)
    wheels.right_front.rpm_limit: 6000.0
    # motor current (A) above which the right_front motor is reported overloaded; set the
    # VESC Motor Current Max to the same value
    wheels.right_front.current_limit: 20.0
    # brake current (A) of SET_CURRENT_BRAKE for the right_front motor
    wheels.right_front.brake_current: 5.0
    # VESC CAN id (App Settings > General > VESC ID) of the left_rear motor
    wheels.left_rear.controller_id: 3
    # +1 or -1: sign that maps the left_rear wheel rpm onto its motor's own sense
    wheels.left_rear.direction: 1
    # motor pole pairs of the left_rear motor (ERPM = rpm x pole pairs; 14 poles = 7)
    wheels.left_rear.motor_pole_pairs: 7
    # largest |rpm| the left_rear wheel may be commanded (paper range 0-6000 rpm)
    wheels.left_rear.rpm_limit: 6000.0
    # motor current (A) above which the left_rear motor is reported overloaded; set the VESC
    # Motor Current Max to the same value
    wheels.left_rear.current_limit: 20.0
    # brake current (A) of SET_CURRENT_BRAKE for the left_rear motor
    wheels.left_rear.brake_current: 5.0
    # VESC CAN id (App Settings > General > VESC ID) of the right_rear motor
    wheels.right_rear.controller_id: 4
    # +1 or -1: sign that maps the right_rear wheel rpm onto its motor's own sense
    wheels.right_rear.direction: -1
    # motor pole pairs of the right_rear motor (ERPM = rpm x pole pairs; 14 poles = 7)
    wheels.right_rear.motor_pole_pairs: 7
    # largest |rpm| the right_rear wheel may be commanded (paper range 0-6000 rpm)
    wheels.right_rear.rpm_limit: 6000.0
    # motor current (A) above which the right_rear motor is reported overloaded; set the VESC
    # Motor Current Max to the same value
    wheels.right_rear.current_limit: 20.0
    # brake current (A) of SET_CURRENT_BRAKE for the right_rear motor
    wheels.right_rear.brake_current: 5.0
    # Options of a run, given on the command line (-p) or as bringup arguments, not here:
    # interface, channel, emulate_controllers, emulate_silent_id, emulate.v_in_v,
    # emulate.temp_fet_c, emulate.temp_motor_c, emulate.motor_open, emulate.status_rate_hz,
    # can_log, autostart

/**/recorder:
  ros__parameters:
    # rosbag2 storage format
    storage: mcap
    # split into a new file after this many bytes (0: never)
    max_bag_size: 0
    # split into a new file after this many seconds (0: never)
    max_bag_duration: 0.0
    # seconds between looks at the graph for the types of requested topics that are not in
    # the contract
    discovery_period_s: 1.0
    # diagnostics turn WARN when no message has arrived for this many wall-clock seconds (a
    # recorder that hears nothing records nothing)
    silence_warn_s: 5.0
    # write the car's 3D scene (scene: MarkerArray, tf) into the bag from odom, gap,
    # wheel_rpm/measured and supervisor/status, so that Foxglove shows the car in a recorded
    # run
    scene: true
    # rate of the 3D scene (scene, tf), Hz: wall clock in live_view, the node clock (sim
    # time) in the recorder
    scene_rate_hz: 10.0
    # the scene draws every air gap this many times its size (heights, pitch and roll; the
    # labels give the true mm)
    gap_magnification: 1.0  # a 64 mm hover gap beside 400 mm wheels shows as it is
    # the scene's wheels turn at this fraction of their measured rpm (at the scene's rate a
    # wheel drawn at 3500 rpm would only flicker; 1: true speed)
    spin_scale: 0.1  # 150 rpm drawn as 15 rpm
    # Options of a run, given on the command line (-p) or as bringup arguments, not here:
    # output

/**/live_view:
  ros__parameters:
    # most client Twists forwarded per second, all clients together; more are refused and
    # counted
    client_twist_rate_hz: 50.0
    # wall seconds a service call from a client waits for the supervisor before it fails
    service_timeout_s: 5.0
    # diagnostics rate, Hz (wall clock)
    diagnostics_rate_hz: 1.0
    # rate of the 3D scene (scene, tf), Hz: wall clock in live_view, the node clock (sim
    # time) in the recorder
    scene_rate_hz: 10.0
    # the scene draws every air gap this many times its size (heights, pitch and roll; the
    # labels give the true mm)
    gap_magnification: 1.0  # a 64 mm hover gap beside 400 mm wheels shows as it is
    # the scene's wheels turn at this fraction of their measured rpm (at the scene's rate a
    # wheel drawn at 3500 rpm would only flicker; 1: true speed)
    spin_scale: 0.1  # 150 rpm drawn as 15 rpm
    # Options of a run, given on the command line (-p) or as bringup arguments, not here:
    # port, address, client_publish

/**:
  ros__parameters:

    # ---- Car body, auxiliary wheels and physics step (pmeds_ros.physics.car_specs) ----
    # total mass of the car (kg)
    car.mass_kg: 2540.0
    # front-rear EDW spacing (m)
    car.wheelbase_m: 2.92
    # left-right EDW spacing (m)
    car.track_m: 1.64
    # EDW air gap with the car on its auxiliary wheels (m)
    car.resting_gap_m: 0.02  # our choice: the paper gives no resting gap for this car
    # gravitational acceleration (m/s^2)
    car.gravity_m_s2: 9.80665
    # CG height above the magnet plane (m)
    car.cg_height_m: 0.5
    # roll inertia about the CG (kg m^2)
    car.inertia_xx_kg_m2: 700.0
    # pitch inertia about the CG (kg m^2)
    car.inertia_yy_kg_m2: 2600.0
    # yaw inertia about the CG (kg m^2)
    car.inertia_zz_kg_m2: 2900.0
    # total vertical damping of the EDWs, shared by the four wheels (N s/m); EDS has almost
    # none
    car.heave_damping_ns_m: 600.0  # EDS is nearly undamped: zeta ~ 0.008 at 2.4 Hz
    # auxiliary wheels at x = +-aux_x (m)
    car.aux_x_m: 1.2
    # auxiliary wheels at y = +-aux_y (m)
    car.aux_y_m: 0.7
    # contact stiffness per auxiliary wheel (N/m)
    car.aux_stiffness_n_m: 200000.0  # a car tyre
    # contact damping per auxiliary wheel (N s/m)
    car.aux_damping_ns_m: 16000.0
    # rolling-resistance coefficient
    car.aux_rolling_friction: 0.012
    # lateral friction coefficient
    car.aux_lateral_friction: 0.9
    # speed over which the Coulomb friction is smoothed (m/s)
    car.aux_friction_speed_m_s: 0.05
    # fixed physics step rate (Hz)
    car.physics_rate_hz: 1000.0

    # ---- EDW force model and conductor plate (pmeds_ros.edw.model) ----
    # EDW force model: polynomial | thin_sheet | finite_plate
    edw.model: finite_plate
    # Pole pairs P of the Halbach ring
    edw.pole_pairs: 4
    # Magnet remanence Br, T (for the record: the calibrated edw.f0_n contains it; forces
    # scale as Br^2)
    edw.remanence_t: 1.42  # not in Table 2: the prototype's N35 assumed
    # Inner radius R_i of the ring, m
    edw.inner_radius_m: 0.26
    # Outer radius R_o of the ring, m
    edw.outer_radius_m: 0.4
    # Axial width W of the ring, m
    edw.width_m: 0.28
    # BEGIN calibrated by python -m pmeds_ros.paper.calibration
    # Model the calibrated values were fitted for (written by the calibration; refit with
    # --model after switching edw.model)
    edw.calibrated_model: finite_plate
    # Calibrated force amplitude F0 at zero gap, N (saturated lift)
    edw.f0_n: 24809.586
    # Conductor plate thickness b, m
    plate.thickness_m: 0.14010371
    # Calibrated slip-speed scale: the physical sigma is divided by it (3-D end effects cut
    # the effective conductivity)
    edw.slip_scale: 0.84119974
    # Calibrated multiplier on the 2-D gap decay exponent 2 (P + 1)
    edw.decay_factor: 0.7516846
    # Calibrated radius whose surface speed sets the slip, m (between R_i and 1.3 R_o)
    edw.slip_radius_m: 0.33957776
    # END calibrated
    # Plate conductivity sigma, S/m
    plate.conductivity_s_per_m: 38000000.0
    # Plate (lane) width, m
    plate.width_m: 0.8  # our choice: wider than the 280 mm wheel
    # Weight c of lateral velocity in the effective slip (~ pi R_o / (P W))
    edw.lateral_slip_ratio: 1.1  # not in the paper
    # What the polynomial model does outside its 0-6000 rpm, 5-15 mm domain: warn | raise
    edw.out_of_domain: warn

    # ---- Simulated wheel motors (pmeds_ros.physics.motor) ----
    # rotor + Halbach ring inertia about the axle (kg m^2)
    motor.rotor_inertia_kg_m2: 70.0
    # speed limit; commands are clamped to it (rpm)
    motor.rpm_limit: 6000.0
    # viscous bearing friction (N m per rad/s)
    motor.friction_nm_s: 0.05
    # motor controllers' input voltage (the battery), V
    motor.v_in_v: 600.0  # a traction battery: the modulation reaches 6000 rpm with margin

    # ---- Wheel motor controllers, VESC firmware names (pmeds_ros.vesc_firmware) ----
    # VESC s_pid_kp: speed PID proportional gain (output per ERPM, x 1/20 as the firmware)
    # (firmware default 0.004)
    vesc.s_pid_kp: 0.8976  # 9000 N m per rad/s at the rotor (J 70 kg m^2): an inverter running the VESC arithmetic, our estimate
    # VESC s_pid_ki: speed PID integral gain (output per ERPM s, x 1/20) (firmware default
    # 0.004)
    vesc.s_pid_ki: 24.93  # 250000 N m per rad at the rotor
    # VESC s_pid_kd: speed PID derivative gain (output s per ERPM, x 1/20)
    vesc.s_pid_kd: 0.0001
    # VESC s_pid_kd_filter: speed PID derivative low-pass factor per cycle (1: none)
    vesc.s_pid_kd_filter: 0.2
    # VESC s_pid_min_erpm: ERPM below which the speed loop holds duty 0 (brakes)
    vesc.s_pid_min_erpm: 50.0  # 7 rpm: a direct-drive wheel working at 150 rpm
    # VESC s_pid_ramp_erpms_s: ramp of the speed set-point, ERPM/s (0: no ramp) (firmware
    # default 25000)
    vesc.s_pid_ramp_erpms_s: 25000.0
    # VESC l_current_max: motor current limit, A
    vesc.l_current_max: 5714.0  # 3000 N m at 0.525 N m/A
    # VESC l_current_min: motor braking current limit, A (negative)
    vesc.l_current_min: -5714.0
    # VESC l_in_current_max: battery current limit, A
    vesc.l_in_current_max: 100000.0
    # VESC l_in_current_min: battery regenerative current limit, A (negative)
    vesc.l_in_current_min: -100000.0
    # VESC l_max_duty: largest duty cycle
    vesc.l_max_duty: 0.95
    # VESC l_max_erpm: ERPM limit, forward
    vesc.l_max_erpm: 100000.0
    # VESC l_min_erpm: ERPM limit, reverse (negative)
    vesc.l_min_erpm: -100000.0
    # VESC l_erpm_start: fraction of the ERPM limit where current limiting starts
    vesc.l_erpm_start: 0.8
    # VESC foc_motor_r: motor phase resistance, ohm
    vesc.foc_motor_r: 0.005  # 29 V at the current limit
    # VESC foc_motor_flux_linkage: motor flux linkage, Wb
    vesc.foc_motor_flux_linkage: 0.05  # 0.525 N m/A at 7 pole pairs; 220 V back-EMF at 6000 rpm
    # VESC si_motor_poles: motor poles (2 x pole pairs)
    vesc.si_motor_poles: 14

    # ---- Height sensors (pmeds_ros.physics.sensors) ----
    # height-sensor sample rate (Hz)
    sensor.rate_hz: 200.0
    # x of each height sensor in base_link, LF RF LR RR (m)
    sensor.x_m: [1.46, 1.46, -1.46, -1.46]
    # y of each height sensor in base_link, LF RF LR RR (m)
    sensor.y_m: [0.82, -0.82, 0.82, -0.82]
    # height of each sensor face above the magnet plane, LF RF LR RR (m)
    sensor.mount_offset_m: [0.1, 0.1, 0.1, 0.1]
    # white-noise standard deviation (m)
    sensor.noise_std_m: 0.0001
    # probability that a sample is an outlier
    sensor.outlier_probability: 0.002
    # typical outlier error: +-(0.5 to 1.5) x this value (m)
    sensor.outlier_magnitude_m: 0.003
    # probability that a sample is missing (NaN)
    sensor.dropout_probability: 0.0
    # constant error common to all sensors (m)
    sensor.bias_m: 0.0
    # Range.min_range of the sensors (m)
    sensor.min_range_m: 0.005
    # Range.max_range of the sensors (m)
    sensor.max_range_m: 0.5
    # Range.field_of_view (rad)
    sensor.field_of_view_rad: 0.05

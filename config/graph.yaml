# The node graph of one car, described once: `bringup` and `launch/pmeds.launch.py` both turn
# it into processes through pmeds_ros.tools.graph.plan(), so the two cannot drift.
#
# arguments: what `bringup name:=value` / `ros2 launch pmeds_ros pmeds.launch.py name:=value`
#   accept; the default's type is the argument's type (bool, float, str).
# params_files: given to every node as --params-file, in order; `$config` is the car file.
#   A file `<node name>.yaml` in the config folder is added for that node if it exists.
# nodes: name -> executable (installed in lib/pmeds_ros, or an absolute path), `when` (an
#   expression of the arguments: `use_sim`, `not use_sim`, `record`, `always`), `sim_time`
#   (use_sim_time when use_sim is true; false for the clock source itself), `parameters`
#   (`$arg` takes an argument's value), `remappings`, `required` (its loss ends the bring-up)
#   and `respawn` (restart it after `respawn_delay` s, at most `respawn_max` times),
#   `lockstep_participant` (the name it says READY under to physics_sim, docs/lockstep.md).
#   `$lockstep_participants` is every started node's lockstep_participant, then `lockstep_with`.
#   `when` may join such terms with `or` (`not use_sim or can_in_the_loop`).
# An argument's `requires` gives the values other arguments take while it is true: left
#   unsaid they are set (and bringup says so), given otherwise the bring-up is refused.
arguments:
  use_sim: {default: true, description: 'physics_sim in place of motor_driver and the sensors'}
  record: {default: false, description: 'run the recorder'}
  bag: {default: '', description: 'bag folder of the recorder (empty: pmeds_<date>_<time>)'}
  namespace: {default: '', description: 'namespace of the whole car, e.g. car1'}
  real_time_factor: {default: 1.0, description: 'physics_sim speed against the wall clock
      (0: as fast as the graph answers)'}
  lockstep: {default: true, description: 'physics_sim waits for the graph to answer each
      control instant (false: a free-running clock)'}
  lockstep_with: {default: '', description: 'further lockstep participants physics_sim waits
      for before its first instant, comma-separated (the scenario tool adds itself)'}
  can_in_the_loop: {default: false, description: 'physics_sim takes each wheel''s speed from
      wheel_rpm/measured of a motor_driver (emulated VESCs with interface:=virtual
      emulate_controllers:=true, or real ones on a bench) instead of its motor model; runs at
      real time, free-running (the controllers and CAN follow the wall clock)',
    requires: {use_sim: true, lockstep: false, real_time_factor: 1.0}}
  config: {default: prototype.yaml, description: 'car params file (in config/ or a path);
      empty: none, every node bare with its defaults (the prototype again)'}
  supervisor: {default: true, description: 'run the supervisor (false: open-loop rpm tests)'}
  interface: {default: socketcan, description: 'motor_driver python-can interface'}
  channel: {default: can0, description: 'motor_driver CAN channel'}
  emulate_controllers: {default: false, description: 'motor_driver on a virtual bus answers
      as four VESCs would (whole CAN path without hardware)'}
  can_log: {default: '', description: 'motor_driver candump log of all traffic (empty: none)'}
  respawn: {default: false, description: 'restart supervisor and gap_estimator if they die'}
  landing_grace: {default: 10.0, description: 'wall seconds the rest keeps running after a
      required node is lost (the motor side lands the car meanwhile), before shutdown'}
  stop_timeout: {default: 10.0, description: 'wall seconds a node gets to exit after SIGINT
      before SIGKILL'}
  live_view: {default: false, description: 'run live_view: the graph and the car in 3D for
      the Foxglove app on ws://127.0.0.1:<live_port>'}
  live_port: {default: 8765, description: 'live_view TCP port (0: any free one, logged)'}
  client_publish: {default: false, description: 'live_view lets Foxglove clients drive the
      car (Twists on cmd_vel from the Teleop panel)'}

params_files: [$config]

nodes:
  physics_sim:
    executable: physics_sim
    when: use_sim
    sim_time: false            # it is the clock source
    parameters: {real_time_factor: $real_time_factor, lockstep: $lockstep,
                 lockstep_wait_for: $lockstep_participants, can_in_the_loop: $can_in_the_loop}
    required: true
  motor_driver:
    executable: motor_driver
    when: not use_sim or can_in_the_loop
    # CAN in the loop too it stamps with the wall clock, as on the car: on sim time it stopped
    # publishing about a second into 3 of 5 flights (docs/lockstep.md, "CAN in the loop")
    sim_time: false
    parameters: {interface: $interface, channel: $channel,
                 emulate_controllers: $emulate_controllers, can_log: $can_log}
    required: true
  gap_estimator:
    executable: gap_estimator
    when: always
    sim_time: true
    required: true
    respawn: $respawn
    lockstep_participant: gap_estimator
  supervisor:
    executable: supervisor
    when: supervisor
    sim_time: true
    required: true
    respawn: $respawn
    lockstep_participant: wheel_rpm/command    # it answers each instant with its command
  recorder:
    executable: recorder
    when: record
    sim_time: true
    parameters: {output: $bag}
    required: false
    lockstep_participant: recorder             # READY: the bag starts at the first instant; DONE: it keeps up
  live_view:
    executable: live_view
    when: live_view
    sim_time: true
    parameters: {port: $live_port, client_publish: $client_publish}
    required: false                            # a viewer: never in the lockstep, never needed

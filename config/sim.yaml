# Parameters of the simulator node:
#   seeknet_sim --ros-args --params-file config/sim.yaml -p scenario:=3
# Every name is a field of sim_bridge.sim_node.SimNodeConfig (and sim_bridge.config.SimConfig
# under "sim"); docs/ros_interface.md lists them all. Float parameters
# accept integers ("2" reads as 2.0).
# Parameters not given here (e.g. sim.crowd.*) keep their defaults.
seeknet_sim:
  ros__parameters:
    scenario: 1  # scenario family 1..6 (5 and 6 are the held-out test families)
    seed: 0  # episode seed used at start and by every reset; -1 = a fresh random seed each time
    robots: 1  # number of robots, in namespaces robot_0/ .. robot_{N-1}/
    mode: realtime  # realtime (wall-clock timer) or lockstep (step when every cmd_vel arrived)
    real_time_factor: 1.0  # sim seconds per wall second; 0.0 = as fast as possible
    scan_rate: 10.0  # Hz of sim time; must divide the physics rate 1 / sim.dt
    camera_rate: 10.0  # Hz of sim time; must divide the physics rate 1 / sim.dt
    ground_truth: true  # publish ground_truth/* topics
    sim:
      dt: 0.05  # physics step, seconds: 20 Hz physics
      watchdog_timeout: 0.5  # sim seconds without cmd_vel before a robot is stopped
      stop_on_collision: true  # a robot that would collide keeps its pose, velocity 0
      lidar:  # defaults after CrowdMove: 512 beams over 180 degrees, 6 m
        beams: 512
        fov: 3.141592653589793  # radians (180 degrees); 4.71238898038469 for 270 degrees
        range_min: 0.05  # metres
        range_max: 6.0  # metres
        noise_std: 0.0  # metres
        dropout: 0.0  # probability of no echo (reported as inf)
        mount_height: 0.3  # metres above the floor
      camera:
        enabled: true
        width: 320  # pixels
        height: 240  # pixels
        hfov: 1.2217304763960306  # radians (70 degrees)
        mount_height: 1.1  # metres above the floor
        pitch: 0.0  # radians, positive = tilted down
        range_max: 12.0  # metres
        noise_std: 0.0  # 0-255 intensity units
        lighting: 1.0  # brightness factor

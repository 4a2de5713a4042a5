# Parameters of the policy node:
#   seeknet_policy --ros-args --params-file config/policy.yaml
# Fields of seeknet_core.policy.runtime.PolicyNodeConfig (docs/policy.md explains each).
/**/seeknet_policy:  # any namespace, e.g. robot_0/
  ros__parameters:
    checkpoint: ""  # empty = seeknet_core/checkpoints/policy_default.pt
    controller: policy  # policy | passive | random | shortest_path | greedy (no map: local map from the scan; greedy needs camera_info)
    confidence_threshold: 0.5  # lambda: tracks detected below this are pursued
    rate: 10.0  # Hz, watchdog: commands follow each camera frame; trained with 0.1 s steps
    range_max: 6.0  # metres; the simulator LiDAR's range (scan normalisation)
    arrival_radius: 0.5  # metres from the goal within which the robot stands (0 = never)
    deterministic: false  # sample the action (seeded by seed); true = most likely action
    seed: 0  # the policy's action sampling and the random baseline
    autostart: true  # configure and activate at start-up
    safety:
      stale_after: 0.3  # seconds without scan/odom/tracks -> zero velocity (stop within 0.5 s)
      safety_radius: 0.35  # metres ahead of the robot centre that must be free to drive
      sector_half_width: 0.25  # metres either side of the heading (robot radius + 5 cm)
      lookahead_time: 0.0  # seconds of travel added to the checked distance (v * t)
      v_limits: [0.0, 1.0]  # m/s (paper's action space)
      w_limits: [-1.0, 1.0]  # rad/s (paper's action space)
    recovery:  # progress checker around the learned policy (needs the map topic)
      window: 3.0  # seconds in which the path to the goal must shorten, else stuck (0 = off)
      min_progress: 0.3  # metres of path length to gain per window
      duration: 2.0  # seconds ShortestPath's local planner drives at least once stuck
      exit_progress: 1.0  # metres of path it must gain before handing back (0 = after duration)
      max_duration: 8.0  # seconds after which it hands back regardless
      blocked_window: 1.0  # seconds of commands into the safety corridor in a row -> stuck too (0 = off)
      dodge_walkers: true  # needs people's velocities: from camera_info + tracks (people below)
    people:  # tracked people placed on the floor for the controllers (needs camera/camera_info)
      person_height: 1.72  # metres, depth from the amodal box height
      person_radius: 0.22  # metres from the LiDAR's return to the person's centre
      lidar_agreement: 0.1  # use the LiDAR range when within this fraction of that depth
      alpha: 0.4  # alpha-beta filter position gain
      beta: 0.1  # alpha-beta filter velocity gain
      walking_speed: 0.3  # m/s; slower estimates count as standing
      forget_after: 1.0  # seconds unseen before a person is dropped

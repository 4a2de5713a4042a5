# A real robot: perception, tracking and policy only. The robot's drivers publish, in the
# robot's namespace (root here), camera/image_raw (rgb8/bgr8/mono8), scan (LaserScan) and odom
# (Odometry), and take cmd_vel (Twist). Remap here if the drivers use other names, e.g.
#     remappings: {camera/image_raw: /camera/color/image_raw}
# Wall-clock time (no use_sim_time). A goal is sent on goal_pose (geometry_msgs/PoseStamped).
#   seeknet launch config/launch/robot.yaml
sigint_timeout: 5.0
sigterm_timeout: 3.0
nodes:
  - name: segmentation
    executable: seeknet_segmentation
    parameters: [../segmentation.yaml]
    respawn: true
  - name: tracking
    executable: seeknet_tracking
    parameters: [../tracking.yaml]
    respawn: true
  - name: policy
    executable: seeknet_policy
    parameters: [../policy.yaml]
    respawn: true

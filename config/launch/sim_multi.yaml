# Two simulated robots sharing one simulator: robot_0/ and robot_1/ each run segmentation,
# tracking and policy in their own processes.
#   seeknet launch config/launch/sim_multi.yaml
sigint_timeout: 5.0
sigterm_timeout: 3.0
nodes:
  - name: sim
    executable: seeknet_sim
    parameters: [../sim.yaml]
    params: {robots: 2}
    required: true
  - name: robot_0/segmentation
    executable: seeknet_segmentation
    parameters: [../segmentation.yaml]
    namespace: robot_0
    use_sim_time: true
    respawn: true
  - name: robot_0/tracking
    executable: seeknet_tracking
    namespace: robot_0
    parameters: [../tracking.yaml]
    use_sim_time: true
    respawn: true
  - name: robot_0/policy
    executable: seeknet_policy
    parameters: [../policy.yaml]
    namespace: robot_0
    use_sim_time: true
    respawn: true
  - name: robot_1/segmentation
    executable: seeknet_segmentation
    parameters: [../segmentation.yaml]
    namespace: robot_1
    use_sim_time: true
    respawn: true
  - name: robot_1/tracking
    executable: seeknet_tracking
    namespace: robot_1
    parameters: [../tracking.yaml]
    use_sim_time: true
    respawn: true
  - name: robot_1/policy
    executable: seeknet_policy
    parameters: [../policy.yaml]
    namespace: robot_1
    use_sim_time: true
    respawn: true

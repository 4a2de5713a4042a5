# One simulated robot: simulator + segmentation + tracking + policy, each its own process.
#   seeknet launch config/launch/sim_single.yaml
# Parameter files are relative to this file. Every node but the simulator runs on /clock time.
# Add a recorder with e.g.:
#   - name: record
#     executable: seeknet_record
#     arguments: [-o, bags/run, --all, --exclude, "amodal_masks|debug_image"]
sigint_timeout: 5.0
sigterm_timeout: 3.0
nodes:
  - name: sim
    executable: seeknet_sim
    parameters: [../sim.yaml]
    params: {robots: 1}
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

"""The embodied-recognition policy: network, rewards, targets, safety, training and evaluation.

Paper section "Embodied Recognition": a policy that reads LiDAR scans and the segmentation
masks of weakly detected people and chooses (v, w) velocities that move the robot to a view in
which those people are detected with higher confidence, while reaching its goal without
collisions (reward after CrowdMove, Fan et al. 2018).
"""

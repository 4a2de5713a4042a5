# Training of the default policy (TrainConfig of seeknet_core.policy.train):
#   seeknet train-policy --config config/policy_train.yaml --out runs/policy
# Deviations from the paper, with the evidence in docs/policy.md: a warm start by imitating the
# ShortestPath baseline (DAgger) before PPO; r_h against the best confidence so far in a pursuit; the
# hierarchical goal (subgoal input, geodesic progress; the defaults of PolicyConfig/EnvConfig).
train:
  n_worlds: 8  # worlds stepped together (one robot each)
  total_steps: 500000  # robot transitions; the time budget usually ends the run first
  time_budget_s: 600.0  # seconds of PPO wall clock this session (resume continues)
  n_steps: 128  # per world per rollout
  batch_size: 256
  n_epochs: 3
  learning_rate: 0.00004  # paper (RMSProp)
  rmsprop_eps: 0.00005  # paper
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
  curriculum: [0.0, 0.15, 0.3, 0.5]  # progress at which families 1, 2, 3, 4 join
  checkpoint_every: 20000
  seed: 0
  threads: 2  # torch threads of the PPO update (rollouts: 1, the env worker has the other core)
  env_processes: 2  # this process + 1 worker step the worlds (results as with 1, only faster)
  pretrain_samples: 8000  # teacher-labelled transitions added per warm-start round
  pretrain_rounds: 4  # DAgger: round 0 the teacher drives, then the student (teacher 0.5**round)
  pretrain_expert: ShortestPath  # reached the goal more often as a teacher than Greedy (docs)
  pretrain_epochs: 12  # per round, over all samples so far
  pretrain_learning_rate: 0.001  # Adam, warm start only
  pretrain_value_weight: 0.005  # the value regression shares the features: keep it light
  env:
    families: [1, 2, 3, 4]
    n_robots: 1
    max_steps: 400  # 40 s at dt = 0.1 s
    shield: true  # the node's safety layer in the loop (obstacle ahead -> v = 0), as deployed
    camera_width: 64  # rendered for the masks and the surrogate's visible fraction
    camera_height: 48
    progress: geodesic  # r_g progress along the known-map shortest path (CrowdMove: euclidean)
    policy:
      mask_size: 32  # paper: 244 (configurable; 32 for CPU training throughput)
      human_channels: [8, 16, 16, 16]
      goal_input: subgoal  # s_g = subgoal 2.5 m down the known-map path + path length
      subgoal_lookahead: 2.5
    rewards:
      confidence_reference: best  # paper: previous (farmable by wiggling, docs/policy.md)
      min_rise: 0.02  # paper: 0 (any rise; farmable by creeping closer, docs/policy.md)

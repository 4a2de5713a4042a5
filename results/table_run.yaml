# Input of the committed run (seeknet eval --config results/table_run.yaml --out results ...).
# The Training column: perception trained on Passive views and on ShortestPath views (families
# 1-4, the same config, seed and 1000 optimiser steps each; checkpoints and cards in
# results/perception/, made by `seeknet eval --prepare-perception`), crossed with every testing
# path. No perception model was trained on SeekNet views, so the paper's SeekNet/SeekNet row is
# replaced by Default/SeekNet: the packaged perception and policy, the deployed system.
table1_cells:
  - [Passive, Passive]
  - [Passive, RandomPath]
  - [Passive, ShortestPath]
  - [Passive, Greedy]
  - [Passive, SeekNet]
  - [ShortestPath, Passive]
  - [ShortestPath, RandomPath]
  - [ShortestPath, ShortestPath]
  - [ShortestPath, Greedy]
  - [ShortestPath, SeekNet]
  - [Default, SeekNet]
table2_cells:
  - [Passive, Passive]
  - [Default, SeekNet]
perception_passive: results/perception/perception_passive.pt
perception_shortestpath: results/perception/perception_shortestpath.pt

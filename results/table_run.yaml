# Input of the committed run (seeknet eval --config results/table_run.yaml --out results ...).
# The Training column: perception trained on Passive views, on ShortestPath views and on views
# along the SeekNet policy's path (families 1-4, 4000 frames each, the same config, seed and
# 1500 optimiser steps each; checkpoints and cards in results/perception/, made by
# `seeknet eval --prepare-perception`), crossed with every testing path. Default/SeekNet is the
# deployed system: the packaged perception (a longer training on random views) and policy.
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
  - [SeekNet, SeekNet]
table2_cells:
  - [Passive, Passive]
  - [SeekNet, SeekNet]
perception_passive: results/perception/perception_passive.pt
perception_shortestpath: results/perception/perception_shortestpath.pt
perception_seeknet: results/perception/perception_seeknet.pt

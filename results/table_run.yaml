# Input of the committed run (seeknet eval --config results/table_run.yaml --out results ...).
# Only the packaged perception checkpoint exists (trained on make-perception-data's views), so
# every cell uses it under the training label "Default"; the Passive- and ShortestPath-trained
# models need `seeknet eval --prepare-perception` (two more trainings of the same budget).
table1_cells:
  - [Default, Passive]
  - [Default, RandomPath]
  - [Default, ShortestPath]
  - [Default, Greedy]
  - [Default, SeekNet]
table2_cells:
  - [Default, Passive]
  - [Default, SeekNet]

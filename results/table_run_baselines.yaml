# Input of the committed Table I/II run: every method but SeekNet (its policy checkpoint was
# not committed when the run started, 17:30 UTC); perception = the packaged checkpoint.
table1_cells:
  - [Default, Passive]
  - [Default, RandomPath]
  - [Default, ShortestPath]
  - [Default, Greedy]
table2_cells:
  - [Default, Passive]

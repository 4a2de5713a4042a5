# Input of the committed screening run (seeknet screening --config results/screening_run.yaml
# --out results --seed 0 --detector network --workers 2 --episodes N; N in
# results/screening_run.json): people found by the packaged perception network, the packaged
# SeekNet policy; short episodes to fit the CPU budget left.
methods: [Passive, ShortestPath, Greedy, SeekNet]
robots: [1, 2]
families: [5, 6]
episodes_per_family: 3
duration: 20.0
report_times: [5.0, 10.0, 20.0]

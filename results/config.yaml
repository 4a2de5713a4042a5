families:
- 5
- 6
episodes_per_family: 100
seed: 0
dt: 0.04
horizons:
- 0.08
- 0.16
- 0.32
- 1.0
- 3.0
- 5.0
table1_cells:
- - Passive
  - Passive
- - Passive
  - RandomPath
- - Passive
  - ShortestPath
- - Passive
  - Greedy
- - Passive
  - SeekNet
- - ShortestPath
  - Passive
- - ShortestPath
  - RandomPath
- - ShortestPath
  - ShortestPath
- - ShortestPath
  - Greedy
- - ShortestPath
  - SeekNet
- - Default
  - SeekNet
- - SeekNet
  - SeekNet
table2_cells:
- - Passive
  - Passive
- - SeekNet
  - SeekNet
perception_passive: results/perception/perception_passive.pt
perception_shortestpath: results/perception/perception_shortestpath.pt
perception_seeknet: results/perception/perception_seeknet.pt
perception_default: ''
policy_checkpoint: ''
camera_width: 320
camera_height: 240
screening:
  screeners:
  - name: cough_gesture
    marker: cough
    region_top: 0.55
    min_pixels: 80
    full_pixels: 700
    full_distance: 2.5
    max_distance: 7.0
    full_facing: 0.7853981633974483
    max_facing: 1.9198621771937625
    gain: 2.0
    bias: 0.4
    noise_std: 1.0
  - name: cough_posture
    marker: cough
    region_top: 1.0
    min_pixels: 200
    full_pixels: 1800
    full_distance: 3.0
    max_distance: 8.0
    full_facing: 1.0471975511965976
    max_facing: 2.6179938779914944
    gain: 1.2
    bias: -0.3
    noise_std: 1.2
  - name: flush_colour
    marker: flush
    region_top: 0.15
    min_pixels: 20
    full_pixels: 160
    full_distance: 1.5
    max_distance: 4.5
    full_facing: 0.4363323129985824
    max_facing: 1.2217304763960306
    gain: 2.5
    bias: 0.5
    noise_std: 0.8
  - name: flush_contrast
    marker: flush
    region_top: 0.25
    min_pixels: 30
    full_pixels: 260
    full_distance: 2.0
    max_distance: 5.0
    full_facing: 0.6108652381980153
    max_facing: 1.3962634015954636
    gain: 1.8
    bias: -0.5
    noise_std: 1.0
  - name: mask_detector_a
    marker: mask_worn
    region_top: 0.15
    min_pixels: 20
    full_pixels: 150
    full_distance: 2.0
    max_distance: 6.0
    full_facing: 0.6981317007977318
    max_facing: 1.4835298641951802
    gain: 3.0
    bias: 0.3
    noise_std: 0.7
  - name: mask_detector_b
    marker: mask_worn
    region_top: 0.2
    min_pixels: 25
    full_pixels: 200
    full_distance: 2.5
    max_distance: 6.0
    full_facing: 0.7853981633974483
    max_facing: 1.6580627893946132
    gain: 2.2
    bias: -0.4
    noise_std: 0.9
  prior: 0.5
  threshold: 0.8
  symptom_markers:
  - cough
  - flush
score_threshold: 0.3
score_floor: 0.1
shield: true
tracking_min_visible: 0.1
trajectory_family: 5

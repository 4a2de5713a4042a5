methods:
- Passive
- ShortestPath
- Greedy
- SeekNet
robots:
- 1
- 2
families:
- 5
- 6
episodes_per_family: 25
seed: 0
duration: 20.0
report_times:
- 5.0
- 10.0
- 20.0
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

# Training configuration of the packaged default segmenter (seeknet train-perception --config).
network:
  width_multiplier: 0.5
  decoder_channels: 16
  num_priors: 21
  offset_scale: 32.0
input_width: 320   # native 320x240 frames, letterboxed into 320x256 (8-px bands)
input_height: 256
families: [1, 2, 3, 4]   # 5 and 6 are held out for evaluation
batch_size: 16
learning_rate: 0.003
lr_decay: 0.9
lr_decay_steps: 600
max_steps: 100000
checkpoint_every_s: 240
min_visible_pixels: 9   # 6 at scale 0.8, times (1.25)^2
positive_d_change: 2.236   # 2.0 * sqrt(1.25): d_change grows with sqrt(scale)
ignore_d_change: 3.354
min_positives: 2
flip: true
brightness_jitter: 0.2
threads: 2
seed: 0

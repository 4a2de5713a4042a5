# Training configuration of the packaged default segmenter (seeknet train-perception --config).
network:
  width_multiplier: 0.5
  decoder_channels: 16
  num_priors: 21
  offset_scale: 32.0
input_width: 256   # 320x240 camera frames letterbox exactly (scale 0.8, no border)
input_height: 192
families: [1, 2, 3, 4]   # 5 and 6 are held out for evaluation
batch_size: 16
learning_rate: 0.003
lr_decay: 0.9
lr_decay_steps: 600
max_steps: 100000
checkpoint_every_s: 240
min_visible_pixels: 6
positive_d_change: 2.0
ignore_d_change: 3.0
min_positives: 2
flip: true
brightness_jitter: 0.2
threads: 2
seed: 0

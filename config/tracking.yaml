# Parameters of the tracking node:
#   seeknet_tracking --ros-args --params-file config/tracking.yaml
# Node settings are fields of seeknet_ros.tracking_node.TrackingNodeConfig; everything under
# "tracker" is a field of seeknet_core.tracking.TrackerConfig (docs/tracking.md explains each).
# Not listed here and left at
# their defaults: tracker.principal_x / principal_y (empty = image centre).
/**/seeknet_tracking:
  ros__parameters:
    queue_size: 15  # frames (stamps) waiting for their other inputs (1 s of a 15 Hz camera)
    use_image: true  # wait for camera/image_raw and use it for the appearance cue
    odom_tolerance: 0.2  # seconds between a frame and the odom pose used for it
    marker_lifetime: 0.5  # seconds
    tracker:
      motion_cost: iou  # iou (1 - IoU) or d_change (the paper's relative-change distance)
      iou_gate: 0.2  # smallest IoU of prediction and detection for a match
      d_change_gate: 6.0  # largest d_change for a match, sqrt(pixels)
      high_score: 0.45  # first-stage detections (ByteTrack: 0.5; 0.45 suits the segmenter's Soft-NMS scores)
      low_score: 0.1  # below: ignored; between low and high: second stage only
      new_track_score: 0.6  # an unmatched detection starts a track at or above this
      low_iou_gate: 0.5  # smallest IoU for a low-confidence match
      min_hits: 2  # matched frames in a row before a track is confirmed
      max_lost_time: 8.0  # seconds a hidden person keeps their id
      frame_period: 0.1  # seconds between frames (camera_rate 10 Hz in config/sim.yaml)
      motion_weight: 1.0
      mask_weight: 0.0  # visible-mask overlap cue; off: it added nothing on families 1-4
      appearance_weight: 1.0  # 0.0 disables the colour-histogram cue
      mask_source: visible  # visible (seeknet/instances) or amodal (seeknet/amodal_masks)
      mask_max_age: 2  # frames
      appearance_bins: [16, 8]  # hue, saturation (soft-binned)
      appearance_momentum: 0.9
      appearance_min_pixels: 40
      appearance_min_visible: 0.4  # occluded detections do not use or update appearance
      appearance_veto: 0.6  # Bhattacharyya distance above which a pair never matches
      reid_appearance_gate: 0.35  # re-identification of a lost track beyond the box gate
      reid_distance_gate: 2.5  # ... within this many predicted box heights
      lost_track_penalty: 0.15  # added to a lost track's costs, so a track seen a frame ago wins ties
      duplicate_iou: 0.85  # lost track merged into a matched one this close and alike
      pursuit_lambda: 0.6  # the paper's lambda (its value is not given in the paper)
      pursuit_memory: 2.0  # seconds
      confidence_history: 10  # frames
      ego_motion: true  # use odom to correct predictions for the robot's motion
      odometry_jump: [1.5, 1.0]  # m, rad between two frames: a reset odometry frame, not motion
      focal_px: 228.5  # pixels (simulator camera: 320 px, 70 deg horizontal field of view)
      image_width: 320
      image_height: 240
      person_height: 1.72  # metres
      std_weight_position: 0.05
      std_weight_velocity: 0.00625

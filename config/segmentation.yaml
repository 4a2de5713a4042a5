# Parameters of the segmentation node (any namespace, e.g. robot_0/):
#   seeknet_segmentation --ros-args --params-file config/segmentation.yaml
# Every field is a field of seeknet_ros.segmentation_node.SegmentationNodeConfig, i.e. of
# seeknet_core.perception.model.SegmenterConfig plus autostart (docs/perception.md explains
# each).
/**/seeknet_segmentation:
  ros__parameters:
    checkpoint: ""  # .pt file (its .json card beside it); "" = packaged default; never downloads
    input_width: 0  # network input, pixels, multiple of 32; 0 = the checkpoint's (320)
    input_height: 0  # 0 = the checkpoint's (256); any image size is letterboxed into it
    score_threshold: 0.30  # person confidence after Soft-NMS decay, [0, 1] (chosen on validation)
    nms_threshold: 0.35  # Soft-NMS IoU: above it a lower-scoring box's score is multiplied by 1 - IoU
    min_mask_pixels: 6  # detections with fewer visible pixels (source image) are dropped
    max_detections: 32
    backend: onnx  # onnx (onnxruntime, faster on CPU) or torch
    threads: 1  # CPU threads for inference
    image_reliability: auto  # camera/image_raw: auto (reliable when all its publishers are), reliable, best_effort
    autostart: true  # configure + activate on start (no lifecycle manager in this install)

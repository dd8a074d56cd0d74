# fovea's saliency detector: YOLO-11n (Ultralytics' yolo11.yaml at scale n, layers 0-22
# unchanged) with a fourth detection level at stride 4 (P2) for the ball, which is 2-3 pixels
# across at the default FFoV and was never found by the stride-8 level (models/detector/README.md).
#
# The new level is appended *after* the three stock levels, so that
#  - every layer and head branch of the stock model keeps its name and shape (a trained
#    yolo11n.yaml checkpoint initialises all of them; only layers 23-25 and the head's fourth
#    branch start random),
#  - the head's channel widths, which Ultralytics derives from its first input, stay those of
#    the stride-8 level (64),
#  - the stride-8 feature map that fovea exports as `p3` is still layer 16.
# Detect handles levels in any stride order (anchors and strides are made per level).

nc: 4
scale: n
scales:
  # [depth, width, max_channels]
  n: [0.50, 0.25, 1024]

backbone:
  # [from, repeats, module, args]
  - [-1, 1, Conv, [64, 3, 2]] # 0-P1/2
  - [-1, 1, Conv, [128, 3, 2]] # 1-P2/4
  - [-1, 2, C3k2, [256, False, 0.25]] # 2 (the stride-4 map the new level reads)
  - [-1, 1, Conv, [256, 3, 2]] # 3-P3/8
  - [-1, 2, C3k2, [512, False, 0.25]]
  - [-1, 1, Conv, [512, 3, 2]] # 5-P4/16
  - [-1, 2, C3k2, [512, True]]
  - [-1, 1, Conv, [1024, 3, 2]] # 7-P5/32
  - [-1, 2, C3k2, [1024, True]]
  - [-1, 1, SPPF, [1024, 5]] # 9
  - [-1, 2, C2PSA, [1024]] # 10

head:
  - [-1, 1, nn.Upsample, [None, 2, "nearest"]]
  - [[-1, 6], 1, Concat, [1]] # cat backbone P4
  - [-1, 2, C3k2, [512, False]] # 13

  - [-1, 1, nn.Upsample, [None, 2, "nearest"]]
  - [[-1, 4], 1, Concat, [1]] # cat backbone P3
  - [-1, 2, C3k2, [256, False]] # 16 (P3/8-small)

  - [-1, 1, Conv, [256, 3, 2]]
  - [[-1, 13], 1, Concat, [1]] # cat head P4
  - [-1, 2, C3k2, [512, False]] # 19 (P4/16-medium)

  - [-1, 1, Conv, [512, 3, 2]]
  - [[-1, 10], 1, Concat, [1]] # cat head P5
  - [-1, 2, C3k2, [1024, True]] # 22 (P5/32-large)

  - [16, 1, nn.Upsample, [None, 2, "nearest"]] # 23
  - [[-1, 2], 1, Concat, [1]] # 24 cat backbone P2
  - [-1, 1, C3k2, [128, False]] # 25 (P2/4-xsmall, 32 channels)

  - [[16, 19, 22, 25], 1, Detect, [nc]] # 26 Detect(P3, P4, P5, P2)

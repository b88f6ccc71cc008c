# Multi-Object Grasp (Chu, Xu and Vela 2018), v2c_drake/detectors/multiobject.py: its recipe.
# `v2c train detector --detector multiobject --data data/gnet --out FILE` runs it (this file is
# the default; --config names another); --epochs, --batch-size and --seed override the values
# here. These values are also the defaults of detectors.train.MultiObjectRecipe.
#
# Trained from scratch: the paper's ResNet-50 starts from ImageNet weights, which cannot be had
# here, so it starts from random ones. Slim (ResNet-50's widths and depths: MULTIOBJECT_PAPER)
# so that it trains on 2 CPU cores; AdamW with the gradient clipped, our choice for a two-stage
# detector from random weights, not the paper's SGD.
#
# The shipped weights were trained by this recipe on depth images whose holes were read as
# height 0, before `preprocess` filled them from the surfaces around them (as it now does in
# training and at run time alike): run again, the recipe trains on filled depth and makes a
# network like the shipped one, not the same weights (docs/results.md#gnet).

# The data set it assumes: GNet's (train split, R, G and the height map; each image's visible
# objects' ground-truth rectangles as the proposals' and the second stage's targets).
data: v2c data gnet --out data/gnet --images 5160 --seed 0

model:
  stem: 16
  widths: [16, 32, 64]            # conv2_x..conv4_x (ResNet-50: 64, 128, 256)
  blocks: [1, 1, 1]               # ResNet-50: 3, 4, 6
  head_width: 64                  # conv5_x (ResNet-50: 512)
  head_blocks: 1                  # ResNet-50: 3
  rpn_width: 64                   # Faster R-CNN: 512
  anchor_sizes: [16.0, 32.0, 64.0]
  aspect_ratios: [0.5, 1.0, 2.0]
  angle_bins: 19                  # the paper's R = 19, plus "not graspable"
  resolution: [180, 240]
  pool_size: 7
  rpn_positive_iou: 0.5
  rpn_negative_iou: 0.3
  rpn_anchors_per_image: 256
  rpn_positive_fraction: 0.5
  rpn_pre_nms: 600
  rpn_nms_iou: 0.7
  proposals_train: 128
  proposals_test: 64
  roi_fg_iou: 0.5
  rois_per_image: 64
  roi_positive_fraction: 0.25
  nms_iou: 0.3
  max_detections: 50
  max_grasps: 32

train:
  # On the reference machine's 2 CPU cores an epoch of the 5,160-image set's 3,081 training
  # images takes 6-7 min alone (two stages, RoI align per proposal): the 4 epochs 26 min.
  epochs: 4
  batch_size: 4
  optimizer: {name: adam, lr: 1.0e-3, weight_decay: 1.0e-4}
  schedule: {shape: cosine, per: step, warmup: 50}
  clip: 10.0
  images: null
  val_images: 24
  cache: true                     # ~0.3 MB an image in memory (float16): ~1 GB
  seed: 0

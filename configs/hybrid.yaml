# Hybrid Grasp's visual detector (Guo et al. 2017), v2c_drake/detectors/hybrid.py: its recipe.
# `v2c train detector --detector hybrid --data data/gnet --out FILE` runs it (this file is the
# default; --config names another); --epochs, --batch-size and --seed override the values here.
# These values are also the defaults of detectors.train.HybridRecipe.
#
# Trained from scratch: the paper's ZF-net starts from ImageNet weights, which cannot be had
# here, so it starts from random ones. Slim widths (ZF-net's are 96, 256, 384, 384, 256) so that
# it trains on 2 CPU cores; AdamW, our choice for random weights, not the paper's SGD. The
# tactile branch is not here (the simulation records no touch; it only shapes training).

# The data set it assumes: GNet's (train split, RGB; each image's visible objects' ground-truth
# rectangles as the anchors' targets).
data: v2c data gnet --out data/gnet --images 5160 --seed 0

model:
  widths: [32, 64, 96, 96, 64]        # conv1..conv5
  head_width: 64
  anchor_sizes: [16.0, 32.0, 64.0]
  aspect_ratios: [0.5, 1.0, 2.0]
  angle_bins: 18
  resolution: [180, 240]
  positive_iou: 0.5
  negative_iou: 0.3
  anchors_per_image: 256
  positive_fraction: 0.5
  score_threshold: 0.5
  pre_nms: 300
  nms_iou: 0.3
  max_detections: 50

train:
  # On the reference machine's 2 CPU cores (shared with other jobs) the 20 epochs took 20 min,
  # the first longest (it reads the images).
  epochs: 20
  batch_size: 8
  optimizer: {name: adam, lr: 1.0e-3, weight_decay: 1.0e-4}
  schedule: {shape: cosine, per: step, warmup: 50}
  clip: null
  images: null
  val_images: 24
  cache: true                         # ~0.3 MB an image in memory (float16): ~1 GB
  seed: 0

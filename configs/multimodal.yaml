# Multi-Modal Grasp (Kumra and Kanan 2017), v2c_drake/detectors/multimodal.py: its recipe.
# `v2c train detector --detector multimodal --data data/gnet --out FILE` runs it (this file is the
# default; --config names another); --epochs, --batch-size and --seed override the values here.
# These values are also the defaults of detectors.train.MultiModalRecipe.
#
# Trained from scratch: the paper's two ResNet-50 streams start from ImageNet weights, which
# cannot be had here, so both start from random ones. Slim (1.28 M parameters; ResNet-50's
# widths would be 49.4 M) so that it trains on 2 CPU cores; AdamW, our choice for random
# weights, not the paper's optimiser.
#
# The shipped weights were trained by this recipe on depth images whose holes were read as
# height 0, before `preprocess` filled them from the surfaces around them (as it now does in
# training and at run time alike): run again, the recipe trains on filled depth and makes a
# network like the shipped one, not the same weights (docs/results.md#gnet).

# The data set it assumes: GNet's (train split; one crop around each visible object's true
# instance mask, its ground-truth rectangle the target).
data: v2c data gnet --out data/gnet --images 5160 --seed 0

model:
  crop_size: 64                 # S (the paper: 224)
  stem: 16                      # ResNet-50: 64
  widths: [16, 32, 64, 128]     # ResNet-50: 64, 128, 256, 512
  blocks: [1, 1, 1, 1]          # ResNet-50: 3, 4, 6, 3
  hidden: [256]                 # the paper: 512, 512
  context: 1.5
  min_side_px: 48.0

train:
  # On the reference machine's 2 CPU cores (shared with other jobs) the 12 epochs of the
  # 5,160-image set's ~21,000 training crops took 29 min, the first longest (it reads the images).
  epochs: 12
  batch_size: 32                # crops a step
  optimizer: {name: adam, lr: 1.0e-3, weight_decay: 1.0e-4}
  schedule: {shape: cosine, per: step, warmup: 50}
  clip: null
  images: null
  val_images: 24                # val-split images whose crops give the validation loss
  cache: true                   # 32 KB a crop in memory (float16): ~0.7 GB
  seed: 0

# GR-ConvNet (Kumra, Joshi and Sahin 2020), v2c_drake/detectors/grconvnet.py: its recipe.
# `v2c train detector --detector grconvnet --data data/gnet --out FILE` runs it (this file is the
# default; --config names another); --epochs, --batch-size and --seed override the values here.
# These values are also the defaults of detectors.train.GRConvNetRecipe.
#
# Trained from scratch: random weights, as every detector here (no ImageNet weights can be had
# here; GR-ConvNet itself has none to start from). Slim: C = 16 (the paper's 32) so that it trains
# on 2 CPU cores, at GNet's 180 x 240 resolution.
#
# The shipped weights were trained by this recipe on depth images whose holes were read as
# height 0, before `preprocess` filled them from the surfaces around them (as it now does in
# training and at run time alike): run again, the recipe trains on filled depth and makes a
# network like the shipped one, not the same weights (docs/results.md#gnet).

# The data set it assumes: GNet's (train split; each image's visible objects' ground-truth
# rectangles, their centre thirds as the quality, angle and width maps).
data: v2c data gnet --out data/gnet --images 5160 --seed 0

model:
  channels: 16          # C (the paper: 32)
  residual_blocks: 5    # the paper's
  resolution: [180, 240]
  max_opening_px: 150.0

train:
  # On the reference machine's 2 CPU cores an epoch of the 5,160-image set's 3,081 training
  # images takes 8-9 min alone, the first 12 min (it reads the images); the paper: 50 epochs of
  # Cornell.
  epochs: 6
  batch_size: 8                                                     # the paper's
  optimizer: {name: adam, lr: 1.0e-3, weight_decay: 1.0e-4}         # Adam at 1e-3, as the paper
  schedule: {shape: cosine, per: step, warmup: 50}
  clip: null
  images: null          # all of the set's images
  val_images: 24        # val-split images for the per-epoch validation loss
  cache: true           # ~0.7 MB an image in memory (float16): ~2.5 GB for the whole set
  seed: 0

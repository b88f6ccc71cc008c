# GNet-RGB, models/weights/gnet_rgb.pt: how it was made (docs/results.md, "How the shipped
# weights were made"). `v2c train gnet --config configs/gnet_rgb.yaml --data data/gnet --out FILE`
# runs it again; a flag on the command line overrides the value here. These values are the
# defaults of `v2c train gnet --input rgb`.

# The data set it assumes: trained on its train split, validated on its val split; the test
# split is read only by the evaluations.
data: v2c data gnet --out data/gnet --images 5160 --seed 0

model:
  input: rgb
  segnet: {in_channels: 3, widths: [16, 32, 64, 128], convs_per_stage: [1, 1, 2, 2], num_classes: 18}
  classifier: {input_size: 64, widths: [32, 64, 128, 128, 256], hidden: [256, 128], num_classes: 17,
               dropout: 0.3}
  resolution: [180, 240]
  split_by_category: true

train:
  batch_size: 10
  optimizer: {name: adam, lr: 2.0e-3, weight_decay: 1.0e-4}  # AdamW; the paper's SGD: `--optimizer sgd`
  schedule: {shape: cosine, per: step, warmup: 20}
  max_crops: 24
  val_images: 100
  seed: 0
  colour_augment: true  # relit by shifts.TRAINING's gnet_brightness and gnet_colour_balance
  # CNet's masker sees demonstrations on other tables and smeared by motion: half the images'
  # backgrounds repainted (gnet_repaint_*), half smeared (gnet_blur_probability, gnet_motion_blur_px)
  table_augment: true
  blur_augment: true
  classifier:  # the classifier alone on crops of the SegNet's own clusters
    optimizer: {name: adam, lr: 1.0e-3, weight_decay: 1.0e-4}
    schedule: {shape: cosine, per: step, warmup: 0}
    batch_size: 64
    min_cluster_overlap: 0.5

init: null  # random weights

stages:
  # 5 joint epochs on the 3,081 training images (19 min), then the classifier stage (17 min)
  - name: train
    images: null
    runs: [{epochs: 5, classifier_epochs: 4}]

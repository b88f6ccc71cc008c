# GNet-RGBD, models/weights/gnet_rgbd.pt: how it was made (docs/results.md, "How the shipped
# weights were made"). `v2c train gnet --config configs/gnet_rgbd.yaml --data data/gnet --out FILE`
# runs it again; a flag on the command line overrides the value here. These values are also the
# defaults of `v2c train gnet` (gnet.train.GNetRecipe).

# The shipped weights were trained by this recipe on depth images whose holes were read as
# height 0, before `preprocess` filled them from the surfaces around them (as it now does in
# training and at run time alike): run again, the recipe trains on filled depth and makes a
# network like the shipped one, not the same weights (docs/results.md#gnet).

# The data set it assumes: trained on its train split, validated on its val split; the test
# split is read only by the evaluations.
data: v2c data gnet --out data/gnet --images 5160 --seed 0

model:
  input: rgbd
  segnet: {in_channels: 4, widths: [16, 32, 64, 128], convs_per_stage: [1, 1, 2, 2], num_classes: 18}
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
  classifier:  # the classifier alone on crops of the SegNet's own clusters
    optimizer: {name: adam, lr: 1.0e-3, weight_decay: 1.0e-4}
    schedule: {shape: cosine, per: step, warmup: 0}
    batch_size: 64
    min_cluster_overlap: 0.5

init: null  # random weights

stages:
  # 10 joint epochs, then 4 classifier-stage epochs, on the 3,081 training images (52 min)
  - name: train
    images: null
    runs: [{epochs: 10, classifier_epochs: 4}]
  # then from those weights, a new cosine: 8 joint and 4 classifier epochs on the same images
  # (35 min); the val IoU rose from 0.951 to 0.959
  - name: fine_tune
    images: null
    runs: [{epochs: 8, classifier_epochs: 4}]

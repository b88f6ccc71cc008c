# The frame encoder, models/weights/frame_encoder.pt: how it was made (docs/results.md, "How the
# shipped weights were made"; 986 s, final loss 0.575). `v2c train encoder --config
# configs/frame_encoder.yaml --data data/demos data/demos_wide` runs it again; a flag on the
# command line overrides the value here. These values are also the defaults of `v2c train encoder`
# (cnet.train.EncoderRecipe).

# the two sets it assumes, the station's and the wide one (`--data data/demos data/demos_wide`)
data: v2c data demos --out data/demos --clips 4000 --seed 0; v2c data demos --out data/demos_wide --clips 4000 --seed 1 --ranges wide

model: {input_size: 80, widths: [8, 16, 32, 64], feature_dim: 512, num_classes: 56}
masker: gnet  # VDM views cut with GNet-RGB's masks (models/weights/gnet_rgb.pt)
frames_per_clip: 3
epochs: 8
batch_size: 32
optimizer: {name: adam, lr: 3.0e-3, weight_decay: 1.0e-4}  # AdamW
# torch's OneCycleLR with its defaults: up from lr / 25 to lr over 30% of the steps, then down
# to lr / 25 / 1e4; Adam's beta1 from 0.95 to 0.85 and back
schedule: {shape: one_cycle, per: step, pct_start: 0.3, div_factor: 25.0, final_div_factor: 1.0e+4,
           momentum: [0.85, 0.95]}
seed: 0

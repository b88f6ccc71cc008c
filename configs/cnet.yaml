# CNet, models/weights/cnet.pt: how it was made (docs/results.md, "How the shipped weights were
# made"; 20 epochs after the frame encoder, configs/frame_encoder.yaml). `v2c train cnet
# --config configs/cnet.yaml --data data/demos data/demos_wide` runs it again; a flag on the
# command line overrides the value here. These values are also the defaults of `v2c train cnet`
# (cnet.train.CaptionRecipe).

# the two sets it assumes, the station's and the wide one (`--data data/demos data/demos_wide`)
data: v2c data demos --out data/demos --clips 4000 --seed 0; v2c data demos --out data/demos_wide --clips 4000 --seed 1 --ranges wide

model: {frame_feature_dim: 512, vdm_feature_dim: 1024, use_vdm: true, hidden: 512, num_frames: 30,
        max_words: 30, vocab_size: 29, word_embed: 256, dropout: 0.2}
encoder: models/weights/frame_encoder.pt  # frame features (configs/frame_encoder.yaml makes it)
masker: gnet  # VDM views cut with GNet-RGB's masks (models/weights/gnet_rgb.pt)
epochs: 20
batch_size: 32
optimizer: {name: adam, lr: 2.0e-3, weight_decay: 0.01}  # AdamW
schedule: {shape: cosine, per: epoch, warmup: 0}  # from lr at the first epoch towards 0
grad_clip: 5.0
seed: 0

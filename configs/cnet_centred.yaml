# CNet with its frame features centred over the clip (CaptionConfig.centre_frames): measured,
# not shipped (docs/results.md, "Distribution shifts"). `v2c train cnet --config
# configs/cnet_centred.yaml --data data/demos --out FILE` trains it on the shipped frame
# encoder's features; a flag on the command line overrides the value here (`--encoder FILE`
# for another frame encoder). Otherwise configs/cnet.yaml, the shipped CNet's recipe.

data: v2c data demos --out data/demos --clips 4000 --seed 0  # the data set it assumes

model: {frame_feature_dim: 512, vdm_feature_dim: 1024, use_vdm: true, hidden: 512, num_frames: 30,
        max_words: 30, vocab_size: 29, word_embed: 256, dropout: 0.2,
        centre_frames: true}
encoder: models/weights/frame_encoder.pt  # frame features (configs/frame_encoder.yaml makes it)
masker: gnet  # VDM views cut with GNet-RGB's masks (models/weights/gnet_rgb.pt)
epochs: 20
batch_size: 32
optimizer: {name: adam, lr: 2.0e-3, weight_decay: 0.01}  # AdamW
schedule: {shape: cosine, per: epoch, warmup: 0}  # from lr at the first epoch towards 0
grad_clip: 5.0
seed: 0

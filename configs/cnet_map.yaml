# CNet-map: CNet reading the paper's VDM (F(V) of the whole difference map of the first and last
# frame's colour masks, paper section III-B) instead of the moved and target views. The design
# comparison of docs/results.md (captions on the val split); not shipped. `v2c train cnet
# --model cnet_map --data data/demos` runs it; a flag on the command line overrides the value
# here. CNet's recipe (configs/cnet.yaml) with the other F(V).

data: v2c data demos --out data/demos --clips 4000 --seed 0  # the data set it assumes

model: {frame_feature_dim: 512, vdm_feature_dim: 512, use_vdm: true, vdm_input: map, hidden: 512,
        num_frames: 30, max_words: 30, vocab_size: 29, word_embed: 256, dropout: 0.2}
encoder: models/weights/frame_encoder.pt  # frame features (configs/frame_encoder.yaml makes it)
masker: gnet  # the VDM's colour masks by GNet-RGB (models/weights/gnet_rgb.pt)
epochs: 20
batch_size: 32
optimizer: {name: adam, lr: 2.0e-3, weight_decay: 0.01}  # AdamW
schedule: {shape: cosine, per: epoch, warmup: 0}  # from lr at the first epoch towards 0
grad_clip: 5.0
seed: 0

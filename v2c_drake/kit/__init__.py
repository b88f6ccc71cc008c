"""The torch kit every network and trainer shares, one job a module, none of them training:

- ``devices``: ``resolve_device``, ``cpu_interface``, ``seed_everything``;
- ``weights``: the one weights-file format (``save_weights``, ``load_weights``), every file read
  by ``load_tensors`` (``torch.load(weights_only=True)``: tensors, never code);
- ``recipes``: a network's training settings from ``configs/*.yaml`` (``load_recipe``), recorded
  with their sha256 in what training writes;
- ``distributed``: a training run's processes under torchrun (``start_process``, ``Process``,
  ``AllReducedBatchNorm``);
- ``optim``: the optimisers and learning-rate schedules of the recipes;
- ``checkpoints``: a run's state after every epoch and its bit-exact resume;
- ``fit``: the one training loop (``start_run``, ``Phase``, ``fit``), every network's trainer
  adding only its step and its evaluation.

Inference (the networks' files, the run-time systems) imports ``devices`` and ``weights`` only.
"""

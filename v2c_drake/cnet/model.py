"""CNet (paper section III-B) and the V2C baseline (Nguyen et al., ICRA 2018), one class.

Both are LSTM sequence-to-sequence captioners over 30 uniformly sampled frames:

    x_t = [W_I F(I_t) ; W_V F(V)]     t = 1..30        (CNet: frame and VDM feature, each
                                                        projected to half of the input units)
    x_t = W_I F(I_t)                                   (V2C: the frame feature alone)
                                                       (``centre_frames``: F(I_t) minus its
                                                        mean over the clip's 30 frames)
    h_enc, c_enc = EncoderLSTM(x_1..x_30)              (512 units)
    DecoderLSTM starts from (h_enc, c_enc) and reads <bos> w_1 .. w_{m-1}; a linear softmax
    layer over the vocabulary predicts w_1 .. w_m, w_m = <eoc>, m <= 30.

``CaptionConfig.use_vdm`` chooses: True is CNet, False is V2C; ``vdm_input`` what F(V) is: "views"
(ours, the moved and the target view's features: ``vdm.vdm_views``) or "map" (the paper's, the
whole VDM's feature). Training is teacher forcing with
cross entropy over the words and <eoc> (padding ignored); decoding is greedy or beam search, up
to ``max_words`` ids, stopping at <eoc>.
"""

from __future__ import annotations

import dataclasses
import math
import os

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from v2c_drake.cnet.backbones import BACKBONES
from v2c_drake.commands import BOS_ID, EOC_ID, PAD_ID, VOCAB, VOCABULARY, Vocabulary
from v2c_drake.errors import InputError
from v2c_drake.kit.weights import load_weights, save_weights

TRAIN_HINT = "train one with `v2c train cnet --data DIR --model cnet|cnet_map|v2c --out FILE`"


VDM_INPUTS = {"views": 2, "map": 1}  # CaptionConfig.vdm_input -> backbone features in F(V)


@dataclasses.dataclass
class CaptionConfig:
    frame_feature_dim: int = 512  # D_f, width of F(I_t)
    vdm_feature_dim: int = 1024  # D_v, width of F(V): 2 D_f for the views, D_f for the map
    # (``features.encode_clip``; ignored when use_vdm is False)
    use_vdm: bool = True  # True: CNet; False: the V2C baseline (frame features only)
    vdm_input: str = "views"  # F(V) of "views" (the moved and the target view) or "map" (the VDM)
    hidden: int = 512  # LSTM units of encoder and decoder; also the encoder's input width
    num_frames: int = 30  # frames sampled uniformly per clip
    max_words: int = 30  # ids per caption: words, <eoc>, <pad>...
    vocab_size: int = len(VOCABULARY)
    word_embed: int = 256  # word embedding width (decoder input)
    dropout: float = 0.2
    # the network whose features F(I_t), F(V) this model reads (``backbones.BACKBONES``): "ours"
    # (the project's FrameEncoder, 512-d), "vgg16" (4096-d) or "inception_v3" (2048-d), and the
    # sha256 of the backbone weights it was trained with: the frame encoder's file for "ours"
    # (None: not recorded), the ImageNet weights otherwise (None: a seeded random initialisation)
    backbone: str = "ours"
    backbone_sha256: str | None = None
    # F(I_t) minus its mean over the clip's T frames before the projection: what stays the same
    # through a clip (the table top, the light, the camera's view of the scene) drops out of
    # the frame input, what changes (the hand and the object it carries) is left; the VDM
    # features are not centred (configs/cnet_centred.yaml; docs/results.md)
    centre_frames: bool = False

    def __post_init__(self):
        if self.backbone not in BACKBONES:
            raise ValueError(f"backbone {self.backbone!r}: allowed {', '.join(BACKBONES)}")
        if self.vdm_input not in VDM_INPUTS:
            raise ValueError(f"vdm_input {self.vdm_input!r}: allowed {', '.join(VDM_INPUTS)}")
        if self.backbone != "ours":
            width = BACKBONES[self.backbone].feature_dim
            vdm_width = VDM_INPUTS[self.vdm_input] * width
            if (self.frame_feature_dim, self.vdm_feature_dim) != (width, vdm_width):
                raise ValueError(f"backbone {self.backbone} gives {width}-d features: "
                                 f"frame_feature_dim must be {width} and vdm_feature_dim {vdm_width}")


MODELS = {"cnet": {"use_vdm": True, "vdm_input": "views"},  # --model NAME -> CaptionConfig fields
          "cnet_map": {"use_vdm": True, "vdm_input": "map"},
          "v2c": {"use_vdm": False, "vdm_input": "views"}}


def model_name(config: CaptionConfig) -> str:
    """The ``MODELS`` name of ``config``: "cnet", "cnet_map" (CNet reading the paper's whole
    VDM) or "v2c"."""
    return "v2c" if not config.use_vdm else "cnet" if config.vdm_input == "views" else "cnet_map"


def model_config(name: str, **overrides) -> CaptionConfig:
    """``CaptionConfig`` for ``--model NAME`` (``MODELS``) with the frame encoder's widths."""
    return with_model(CaptionConfig(**overrides), name)


def with_model(config: CaptionConfig, name: str) -> CaptionConfig:
    """``config`` as the model ``name`` (``MODELS``), its F(V) width set to match."""
    if name not in MODELS:
        raise InputError(f"model {name!r}: expected {', '.join(MODELS)}")
    fields = MODELS[name]
    return dataclasses.replace(config, **fields,
                               vdm_feature_dim=VDM_INPUTS[fields["vdm_input"]] * config.frame_feature_dim)


def with_backbone(config: CaptionConfig, backbone: str) -> CaptionConfig:
    """``config`` reading ``backbone``'s features (``backbones.BACKBONES``): its feature widths
    set to the backbone's (D for F(I_t), 2D or D for F(V); "ours": the frame encoder's 512)."""
    if backbone not in BACKBONES:
        raise InputError(f"backbone {backbone!r}: allowed {', '.join(BACKBONES)}")
    width = CaptionConfig.frame_feature_dim if backbone == "ours" else BACKBONES[backbone].feature_dim
    return dataclasses.replace(config, backbone=backbone, backbone_sha256=None, frame_feature_dim=width,
                               vdm_feature_dim=VDM_INPUTS[config.vdm_input] * width)


def uniform_frame_indices(num_frames_in_clip: int, num: int = 30) -> np.ndarray:
    """``num`` frame indices spread evenly over ``0..num_frames_in_clip - 1``, first and last
    included, rounded to the nearest frame (int64 (num,), non-decreasing; a clip shorter than
    ``num`` frames repeats frames)."""
    if num_frames_in_clip < 1 or num < 1:
        raise ValueError(f"need at least one frame and one sample, got {num_frames_in_clip}, {num}")
    if num == 1:
        return np.zeros(1, np.int64)
    x = np.arange(num) * (num_frames_in_clip - 1) / (num - 1)
    return np.floor(x + 0.5).astype(np.int64)


class CNet(nn.Module):
    """CNet (``config.use_vdm``) or V2C; see the module docstring."""

    def __init__(self, config: CaptionConfig | None = None):
        super().__init__()
        self.config = c = config or CaptionConfig()
        if c.use_vdm:
            half = c.hidden // 2
            self.frame_proj = nn.Linear(c.frame_feature_dim, half)  # F(I_t) -> first half
            self.vdm_proj = nn.Linear(c.vdm_feature_dim, c.hidden - half)  # F(V) -> second half
        else:
            self.frame_proj = nn.Linear(c.frame_feature_dim, c.hidden)
            self.vdm_proj = None
        self.drop = nn.Dropout(c.dropout)
        self.encoder = nn.LSTM(c.hidden, c.hidden, batch_first=True)
        self.embed = nn.Embedding(c.vocab_size, c.word_embed, padding_idx=PAD_ID)
        self.decoder = nn.LSTM(c.word_embed, c.hidden, batch_first=True)
        self.head = nn.Linear(c.hidden, c.vocab_size)

    # -- encoder ----------------------------------------------------------------------------

    def encode(self, frame_features: torch.Tensor, vdm_features: torch.Tensor | None = None
               ) -> tuple[torch.Tensor, torch.Tensor]:
        """Encoder LSTM's final state (h, c), each (1, B, hidden).

        frame_features: (B, T, D_f), T = num_frames; vdm_features: (B, D_v) for CNet, None for V2C.
        """
        c = self.config
        if frame_features.ndim != 3 or frame_features.shape[-1] != c.frame_feature_dim:
            raise ValueError(f"frame_features must be (B, T, {c.frame_feature_dim}), "
                             f"got {tuple(frame_features.shape)}")
        if c.centre_frames:
            frame_features = frame_features - frame_features.mean(dim=1, keepdim=True)  # (B, T, D_f)
        x = self.frame_proj(frame_features)  # (B, T, hidden/2) or (B, T, hidden)
        if c.use_vdm:
            if vdm_features is None:
                raise ValueError("CNet (use_vdm=True) needs vdm_features (B, D_v)")
            if vdm_features.shape != (frame_features.shape[0], c.vdm_feature_dim):
                raise ValueError(f"vdm_features must be ({frame_features.shape[0]}, "
                                 f"{c.vdm_feature_dim}), got {tuple(vdm_features.shape)}")
            v = self.vdm_proj(vdm_features)  # (B, hidden/2), the same at every step
            x = torch.cat([x, v[:, None, :].expand(-1, x.shape[1], -1)], dim=-1)  # (B, T, hidden)
        elif vdm_features is not None:
            raise ValueError("the V2C baseline (use_vdm=False) takes no vdm_features; pass None")
        _, (h, cell) = self.encoder(self.drop(x))  # each (1, B, hidden)
        return h, cell

    # -- training ---------------------------------------------------------------------------

    def forward(self, frame_features: torch.Tensor, vdm_features: torch.Tensor | None = None,
                captions: torch.Tensor | None = None):
        """Teacher-forced logits and loss.

        captions: (B, L) ids (words, <eoc>, <pad>), L = max_words. Returns (logits (B, L, V),
        loss): cross entropy in nats per non-pad target, <eoc> included; loss is None without
        captions (then L = 1: the first word's logits).
        """
        B = frame_features.shape[0]
        state = self.encode(frame_features, vdm_features)
        if captions is None:
            inputs = torch.full((B, 1), BOS_ID, dtype=torch.long, device=frame_features.device)
        else:
            bos = torch.full((B, 1), BOS_ID, dtype=torch.long, device=captions.device)
            inputs = torch.cat([bos, captions[:, :-1]], dim=1)  # (B, L): <bos> w_1 .. w_{L-1}
        y, _ = self.decoder(self.drop(self.embed(inputs)), state)  # (B, L, hidden)
        logits = self.head(self.drop(y))  # (B, L, V)
        loss = None
        if captions is not None:
            loss = F.cross_entropy(logits.reshape(-1, logits.shape[-1]), captions.reshape(-1),
                                   ignore_index=PAD_ID)
        return logits, loss

    # -- decoding ---------------------------------------------------------------------------

    def _step(self, tokens: torch.Tensor, state):
        """One decoder step: tokens (N,) -> log-probabilities (N, V) and the new state."""
        y, state = self.decoder(self.embed(tokens)[:, None, :], state)  # y (N, 1, hidden)
        logits = self.head(y[:, 0])  # (N, V)
        logits[:, PAD_ID] = -math.inf  # never emit padding or <bos>
        logits[:, BOS_ID] = -math.inf
        return F.log_softmax(logits, dim=-1), state

    @torch.no_grad()
    def greedy(self, frame_features: torch.Tensor, vdm_features: torch.Tensor | None = None,
               max_words: int | None = None) -> torch.Tensor:
        """Most likely word at each step: (B, max_words) ids, <eoc> then <pad> once finished."""
        was_training = self.training
        self.eval()
        try:
            L = max_words or self.config.max_words
            B = frame_features.shape[0]
            state = self.encode(frame_features, vdm_features)
            tokens = torch.full((B,), BOS_ID, dtype=torch.long, device=frame_features.device)
            out = torch.full((B, L), PAD_ID, dtype=torch.long, device=frame_features.device)
            done = torch.zeros(B, dtype=torch.bool, device=frame_features.device)
            for t in range(L):
                logp, state = self._step(tokens, state)
                tokens = logp.argmax(dim=-1)  # (B,)
                out[:, t] = torch.where(done, torch.full_like(tokens, PAD_ID), tokens)
                done |= tokens == EOC_ID
                if bool(done.all()):
                    break
            return out
        finally:
            self.train(was_training)

    @torch.no_grad()
    def beam_search(self, frame_features: torch.Tensor, vdm_features: torch.Tensor | None = None,
                    beam: int = 3, max_words: int | None = None) -> torch.Tensor:
        """Highest total log-probability caption among ``beam`` hypotheses per clip (no length
        normalisation): (B, max_words) ids, <eoc> then <pad>; a caption with no <eoc> within
        max_words ids fills all of them."""
        was_training = self.training
        self.eval()
        try:
            L = max_words or self.config.max_words
            B = frame_features.shape[0]
            h, c = self.encode(frame_features, vdm_features)  # (1, B, hidden)
            out = torch.full((B, L), PAD_ID, dtype=torch.long, device=frame_features.device)
            for b in range(B):
                ids = self._beam_one((h[:, b:b + 1], c[:, b:b + 1]), beam, L)
                out[b, :len(ids)] = torch.tensor(ids, dtype=torch.long)
            return out
        finally:
            self.train(was_training)

    def _beam_one(self, state, beam: int, L: int) -> list[int]:
        device = state[0].device
        seqs: list[list[int]] = [[]]  # alive hypotheses (without <bos>)
        scores = torch.zeros(1, device=device)  # (n_alive,)
        tokens = torch.full((1,), BOS_ID, dtype=torch.long, device=device)
        finished: list[tuple[float, list[int]]] = []
        for t in range(L):
            logp, state = self._step(tokens, state)  # (n_alive, V)
            total = (scores[:, None] + logp).flatten()  # (n_alive * V,)
            k = min(2 * beam, total.numel())
            top_scores, top = total.topk(k)
            V = logp.shape[1]
            keep_rows, new_seqs, new_scores, new_tokens = [], [], [], []
            for s, flat in zip(top_scores.tolist(), top.tolist()):
                row, word = divmod(flat, V)
                if s == -math.inf:
                    break
                if word == EOC_ID:
                    finished.append((s, seqs[row] + [EOC_ID]))
                elif len(new_seqs) < beam:
                    keep_rows.append(row)
                    new_seqs.append(seqs[row] + [word])
                    new_scores.append(s)
                    new_tokens.append(word)
            best_finished = max((s for s, _ in finished), default=-math.inf)
            if not new_seqs or (finished and best_finished >= max(new_scores)) or t == L - 1:
                if finished:
                    return max(finished, key=lambda f: f[0])[1]
                return new_seqs[0] if new_seqs else seqs[0]
            rows = torch.tensor(keep_rows, dtype=torch.long, device=device)
            state = (state[0][:, rows], state[1][:, rows])
            seqs, scores = new_seqs, torch.tensor(new_scores, device=device)
            tokens = torch.tensor(new_tokens, dtype=torch.long, device=device)
        return seqs[0]

    def caption(self, frame_features: torch.Tensor, vdm_features: torch.Tensor | None = None,
                beam: int = 1, vocabulary: Vocabulary = VOCAB) -> list[str]:
        """Sentences for a batch: greedy when beam == 1, else beam search."""
        if beam == 1:
            ids = self.greedy(frame_features, vdm_features)
        else:
            ids = self.beam_search(frame_features, vdm_features, beam=beam)
        return [vocabulary.decode(row.tolist()) for row in ids]

    # -- weights files ----------------------------------------------------------------------

    def save(self, path: str | os.PathLike, recipe: dict | None = None) -> None:
        """Write the weights file (``kit.weights.save_weights``) to ``path`` atomically; ``recipe``:
        the recipe dict it was trained by, if any."""
        save_weights(path, self, recipe)

    @classmethod
    def load(cls, path: str | os.PathLike) -> CNet:
        """The model saved at ``path``, in eval mode on the CPU; InputError naming the file (and
        how to train one) if it is missing or holds no caption model."""
        return load_weights(path, lambda config: cls(CaptionConfig(**config)), "caption-model", TRAIN_HINT)

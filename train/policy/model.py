"""The Set Transformer scanpath policy of the paper's A.4, as fovea builds its tokens
(`docs/policy.md`).

Per object and frame: ROI-encoder features (+ presence flag), RoIAlign global features
(+ presence flag), the detection box (+ detected flag, + named flag: 1 on the track the
conditioning token names, as the tracker follows the target); per object and planned frame: the
motion-predicted box. Two 1D CNNs (separate weights) aggregate the visual streams over T_o
frames to 64-d each; two MLPs project the concatenated box streams to 32-d each; each part
has its own LayerNorm; the 192-d concatenation is projected to 128-d. Box centres also enter
the box MLPs as sin/cos features. An optional conditioning token (target's global features at
its initial box, the box, a flag) joins the set; its box is embedded by the detection
stream's own layers. A standard 2-layer Transformer encoder (4 heads, 256-d feed-forward, post-norm, ReLU)
with attention masking over padded slots; only object tokens go through the MLP head, which
gives one logit per planned frame.

Attention is written out with matrix products (no fused kernels) so that the ONNX graph is
plain and runs the same in tract.
"""
import math

import torch
import torch.nn as nn

NEG = -1.0e4
# Values per history frame of `det`: box (4), detected flag, named flag (1 on the track the
# conditioning token names: the tracker's identity of the target).
DET_DIM = 6


class TemporalCNN(nn.Module):
    """[B, N, T, D] -> [B, N, 64]: a 1D CNN over time, then the mean over time.

    Layer 1 is a pointwise convolution (D -> 64 per frame), layer 2 a kernel-3 convolution
    across frames with zero padding (64 x 3 -> 64), each followed by ReLU. Both are written as
    matrix products on the (frame-shifted) features, which is the same arithmetic as Conv1d
    but several times faster on a CPU for T_o = 4 and exports to plain MatMul nodes.
    """

    def __init__(self, d_in: int, d_out: int = 64):
        super().__init__()
        self.c1 = nn.Linear(d_in, d_out)
        self.c2 = nn.Linear(3 * d_out, d_out)

    def forward(self, x):
        if self.training:
            # Frames without the object (presence flag 0) are all zeros, so layer 1 gives its
            # bias there; computing it only on the present frames is the same arithmetic and
            # saves most of the work on the sparse ROI stream. Export traces the dense path.
            present = x[..., -1] > 0
            y = self.c1.bias.expand(*x.shape[:-1], self.c1.out_features).clone()
            y[present] = self.c1(x[present])
            y = torch.relu(y)
        else:
            y = torch.relu(self.c1(x))
        p = nn.functional.pad(y, (0, 0, 1, 1))
        t = y.shape[2]
        window = torch.cat([p[:, :, 0:t], p[:, :, 1:t + 1], p[:, :, 2:t + 2]], dim=-1)
        return torch.relu(self.c2(window)).mean(dim=2)


class BoxMLP(nn.Module):
    """[B, N, T, D] concatenated over time -> [B, N, 32].

    Each box centre also enters as sin and cos at `octaves` frequencies (pi, 2 pi, ... 32 pi
    over the image). On the raw coordinates alone the MLP could not tell two neighbouring
    players apart (about 0.02 of the image), so the policy could not match the conditioning
    box to its track; with the encoding it can (`docs/policy.md`).
    """

    def __init__(self, d_in: int, steps: int, d_out: int = 32, octaves: int = 6):
        super().__init__()
        self.register_buffer("freq", math.pi * 2.0 ** torch.arange(octaves, dtype=torch.float32))
        self.net = nn.Sequential(nn.Linear(d_in + steps * 4 * octaves, 64), nn.ReLU(), nn.Linear(64, d_out))

    def forward(self, x):
        b, n = x.shape[:2]
        # sin and cos at pi, the higher octaves by angle doubling (sin 2a = 2 sin a cos a,
        # cos 2a = 1 - 2 sin^2 a): the same values as sin/cos of x * self.freq, but one Sin
        # and one Cos on 1/6 of the elements, which tract runs slowly (docs/benchmarks-history.md).
        a = x[..., 0:2].unsqueeze(-1) * math.pi  # [B, N, T, 2, 1]
        s, c = torch.sin(a), torch.cos(a)
        sines, cosines = [s], [c]
        for _ in range(self.freq.shape[0] - 1):
            two_s = 2.0 * s
            s, c = two_s * c, 1.0 - two_s * s
            sines.append(s)
            cosines.append(c)
        enc = torch.cat(sines + cosines, dim=-1)  # [B, N, T, 2, 2 * octaves]
        return self.net(torch.cat([x.reshape(b, n, -1), enc.reshape(b, n, -1)], dim=-1))


class EncoderLayer(nn.Module):
    """Post-norm Transformer encoder layer (as torch.nn.TransformerEncoderLayer's default)."""

    def __init__(self, d: int = 128, heads: int = 4, ff: int = 256, dropout: float = 0.1):
        super().__init__()
        self.heads = heads
        self.qkv = nn.Linear(d, 3 * d)
        self.out = nn.Linear(d, d)
        self.ff1 = nn.Linear(d, ff)
        self.ff2 = nn.Linear(ff, d)
        self.n1 = nn.LayerNorm(d)
        self.n2 = nn.LayerNorm(d)
        self.drop = nn.Dropout(dropout)

    def forward(self, x, key_bias):
        b, s, d = x.shape
        h = self.heads
        qkv = self.qkv(x).reshape(b, s, 3, h, d // h).permute(2, 0, 3, 1, 4)
        q, k, v = qkv[0], qkv[1], qkv[2]
        att = torch.matmul(q, k.transpose(-1, -2)) / math.sqrt(d // h) + key_bias
        att = self.drop(torch.softmax(att, dim=-1))
        y = torch.matmul(att, v).transpose(1, 2).reshape(b, s, d)
        x = self.n1(x + self.drop(self.out(y)))
        y = self.ff2(self.drop(torch.relu(self.ff1(x))))
        return self.n2(x + self.drop(y))


class SetTransformerPolicy(nn.Module):
    def __init__(self, roi_dim: int, global_dim: int, history: int, horizon: int,
                 d: int = 128, layers: int = 2, heads: int = 4, ff: int = 256):
        super().__init__()
        self.roi_cnn = TemporalCNN(roi_dim + 1)
        self.global_cnn = TemporalCNN(global_dim + 1)
        self.det_mlp = BoxMLP(history * DET_DIM, history)
        self.motion_mlp = BoxMLP(horizon * 4, horizon)
        self.ln_roi = nn.LayerNorm(64)
        self.ln_global = nn.LayerNorm(64)
        self.ln_det = nn.LayerNorm(32)
        self.ln_motion = nn.LayerNorm(32)
        self.proj = nn.Linear(192, d)
        self.history = history
        self.global_dim = global_dim
        self.cond = nn.Sequential(nn.Linear(global_dim + 1, d), nn.ReLU(), nn.Linear(d, d))
        self.layers = nn.ModuleList([EncoderLayer(d, heads, ff) for _ in range(layers)])
        self.head = nn.Sequential(nn.Linear(d, d), nn.ReLU(), nn.Linear(d, horizon))

    def forward(self, roi, glob, det, motion, mask, cond):
        tokens = torch.cat([
            self.ln_roi(self.roi_cnn(roi)),
            self.ln_global(self.global_cnn(glob)),
            self.ln_det(self.det_mlp(det)),
            self.ln_motion(self.motion_mlp(motion)),
        ], dim=-1)
        tokens = self.proj(tokens)
        # The conditioning token: an MLP of the target's global features (and the flag), plus
        # its box embedded exactly as an object's detection stream would embed a box standing
        # still for T_o frames, detected and named (the same MLP, LayerNorm and slice of the
        # projection), so that "this object is the target" is a comparison between like
        # embeddings.
        g = self.global_dim
        box, flag = cond[:, g:g + 4], cond[:, g + 4:g + 5]
        still = torch.cat([box, flag, flag], dim=-1).unsqueeze(1).unsqueeze(1).expand(-1, 1, self.history, -1)
        cbox = self.ln_det(self.det_mlp(still))[:, 0]
        det_proj = self.proj.weight[:, 128:160]
        ctok = self.cond(torch.cat([cond[:, :g], flag], dim=-1)) + torch.matmul(cbox, det_proj.t()) * flag
        x = torch.cat([ctok.unsqueeze(1), tokens], dim=1)
        valid = torch.cat([torch.ones_like(mask[:, :1]), mask], dim=1)
        key_bias = ((1.0 - valid) * NEG).unsqueeze(1).unsqueeze(1)
        for layer in self.layers:
            x = layer(x, key_bias)
        logits = self.head(x[:, 1:]).transpose(1, 2)
        m = mask.unsqueeze(1)
        return logits * m + (1.0 - m) * NEG

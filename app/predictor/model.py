"""The part-aware physics predictor (paper Sec. 3.1) and the segmentation-prior point encoder.

Shapes: B batch, N points, K part prompts (padded, ``prompt_mask`` marks real ones), Dt text dim.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import torch
import torch.nn.functional as F
from torch import nn

N_MATERIALS = 6
RET_DIM = 10  # retrieved (log10 E, nu, log10 rho) scaled, 6 material one-hot, max similarity


@dataclass
class ModelConfig:
    """Dimensions and switches. ``cpu()`` trains here; ``paper()`` is Sec. 5's configuration."""

    text_dim: int = 384  # MiniLM
    point_dim: int = 96  # F_P, the lightweight point MLP
    seg_dim: int = 96  # F_S, the frozen segmentation prior
    align_dim: int = 64  # d_a
    d_model: int = 64  # width after the concat is mapped
    heads: int = 8  # cross-attention heads
    enc_heads: int = 4  # set-transformer encoder heads
    layers: int = 2  # set-transformer encoder layers
    ff_mult: int = 2
    dropout: float = 0.0
    tau: float = 0.07
    region_bias: float = 30.0  # added to the logit of a point's known prompt
    n_points: int = 192  # points the model sees (inputs are subsampled to this)
    knn: int = 16  # neighbours of the segmentation encoder's edge layer
    use_cross_attn: bool = True
    dual_stage: bool = True
    use_assignment: bool = True
    use_seg_prior: bool = True
    use_text: bool = True  # False: the no-text baseline (a) of Table 4
    # Retrieval feature (our addition, not in the paper): each prompt token is extended with the
    # properties of the material names it is most similar to (soft nearest-name lookup in MiniLM space).
    use_retrieval: bool = True
    n_ret_keys: int = 0  # number of material names (set by training from materials_table)
    ret_temp: float = 0.05

    @staticmethod
    def cpu() -> ModelConfig:
        return ModelConfig()

    @staticmethod
    def paper() -> ModelConfig:
        return ModelConfig(
            d_model=512, layers=6, heads=8, enc_heads=8, ff_mult=4, dropout=0.1, n_points=1024, align_dim=128
        )

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class SegConfig:
    out_dim: int = 96
    hidden: int = 48
    knn: int = 12
    n_points: int = 192


def knn_indices(x: torch.Tensor, k: int) -> torch.Tensor:
    """(B, N, 3) -> (B, N, k) indices of the k nearest points, self first.

    The neighbour set is defined exactly, so that ``app.predictor.infer.knn_indices`` (numpy)
    picks the same one: squared distances in float64 summed as (dx² + dy²) + dz² (every step
    an IEEE operation, the same in torch and numpy), each point's own distance set below all
    others, then ordered by (distance, index) with a stable sort. On lattice points many distances
    tie to float32 precision (the float64 distances of the stored coordinates decide those) and
    some tie exactly (the lower index wins)."""
    k = min(k, x.shape[1])
    out = []
    for b in range(0, x.shape[0], 64):  # bounds the (b, N, N) float64 temporaries
        xb = x[b : b + 64].detach().to(torch.float64)
        d2 = torch.zeros(xb.shape[0], xb.shape[1], xb.shape[1], dtype=torch.float64, device=x.device)
        for c in range(xb.shape[-1]):
            dc = xb[..., c].unsqueeze(-1) - xb[..., c].unsqueeze(-2)
            d2 = d2 + dc * dc
        d2.diagonal(dim1=-2, dim2=-1).fill_(-1.0)
        out.append(torch.sort(d2, dim=-1, stable=True).indices[..., :k])
    return torch.cat(out) if out else torch.zeros(0, x.shape[1], k, dtype=torch.long, device=x.device)


def gather_neighbors(f: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """f (B, N, C), idx (B, N, k) -> (B, N, k, C)."""
    B, N, k = idx.shape
    flat = idx.reshape(B, N * k)
    out = torch.gather(f, 1, flat.unsqueeze(-1).expand(-1, -1, f.shape[-1]))
    return out.reshape(B, N, k, f.shape[-1])


class SegPriorEncoder(nn.Module):
    """Per-point part features: point MLP, one kNN edge layer, global context; (B, N, 3) -> (B, N, out_dim).

    Pre-trained with a supervised contrastive loss on the dataset's part labels, then frozen.
    Output rows are L2-normalized.
    """

    def __init__(self, cfg: SegConfig | None = None) -> None:
        super().__init__()
        self.cfg = cfg or SegConfig()
        h = self.cfg.hidden
        self.mlp1 = nn.Sequential(nn.Linear(3, h), nn.GELU(), nn.Linear(h, h))
        self.edge = nn.Sequential(nn.Linear(2 * h + 3, h), nn.GELU(), nn.Linear(h, h))
        self.edge2 = nn.Sequential(nn.Linear(2 * h + 3, h), nn.GELU(), nn.Linear(h, h))
        self.out = nn.Sequential(nn.Linear(3 * h + 3, 2 * h), nn.GELU(), nn.Linear(2 * h, self.cfg.out_dim))

    def _edge(self, layer, f, x, idx):
        nf = gather_neighbors(f, idx)
        nx = gather_neighbors(x, idx) - x.unsqueeze(2)
        e = torch.cat([f.unsqueeze(2).expand_as(nf), nf - f.unsqueeze(2), nx], dim=-1)
        return layer(e).max(dim=2).values

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        idx = knn_indices(x, self.cfg.knn)
        f = self.mlp1(x)
        f1 = self._edge(self.edge, f, x, idx)
        f2 = self._edge(self.edge2, f1, x, idx)
        g = f2.max(dim=1, keepdim=True).values.expand_as(f2)
        return F.normalize(self.out(torch.cat([x, f1, f2, g], dim=-1)), dim=-1)


def proto_contrast_loss(feat: torch.Tensor, labels: torch.Tensor, temp: float = 0.1) -> torch.Tensor:
    """Point-to-part-prototype contrast within each shape (InfoNCE over the shape's parts).

    Each part's prototype is the normalized mean feature of its points; every point is pulled to its
    own part's prototype and pushed from the others'. feat (B,N,C) L2-normalized, labels (B,N) >= 0."""
    B, N, C = feat.shape
    K = int(labels.max()) + 1
    oh = F.one_hot(labels.long(), K).to(feat.dtype)  # (B,N,K)
    cnt = oh.sum(1)  # (B,K)
    proto = F.normalize(oh.transpose(1, 2) @ feat, dim=-1)  # (B,K,C)
    logits = feat @ proto.transpose(1, 2) / temp
    logits = logits.masked_fill((cnt == 0).unsqueeze(1), -1e4)
    return F.cross_entropy(logits.transpose(1, 2), labels.long())


def same_part_rate(feat: torch.Tensor, labels: torch.Tensor, k: int = 10) -> float:
    """Fraction of each point's k most similar points (by feature) in the same part."""
    sim = feat @ feat.transpose(1, 2)
    nb = sim.topk(k + 1, dim=-1).indices[..., 1:]
    same = torch.gather(labels.unsqueeze(1).expand(-1, labels.shape[1], -1), 2, nb) == labels.unsqueeze(-1)
    return float(same.float().mean())


def supcon_loss(
    feat: torch.Tensor, labels: torch.Tensor, temp: float = 0.1, n_anchor: int = 128
) -> torch.Tensor:
    """Supervised contrastive loss within each shape: same-part points attract. feat (B,N,C), labels (B,N)."""
    B, N, _ = feat.shape
    sel = torch.stack([torch.randperm(N, device=feat.device)[:n_anchor] for _ in range(B)])
    f = torch.gather(feat, 1, sel.unsqueeze(-1).expand(-1, -1, feat.shape[-1]))
    y = torch.gather(labels, 1, sel)
    sim = f @ f.transpose(1, 2) / temp
    eye = torch.eye(sim.shape[1], dtype=torch.bool, device=feat.device)
    sim = sim.masked_fill(eye, -1e9)
    logp = sim - torch.logsumexp(sim, dim=-1, keepdim=True)
    pos = (y.unsqueeze(1) == y.unsqueeze(2)) & ~eye
    npos = pos.sum(-1).clamp(min=1)
    return -((logp * pos).sum(-1) / npos).mean()


class _CrossAttn(nn.Module):
    """Pre-norm multi-head cross-attention with a residual: points query text tokens."""

    def __init__(self, d: int, heads: int, dropout: float) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(d)
        self.mha = nn.MultiheadAttention(d, heads, dropout=dropout, batch_first=True)

    def forward(self, h, tokens, key_padding_mask=None, bias=None):
        q = self.norm(h)
        mask = None
        if bias is not None:  # (B, N, K) additive, repeated per head
            mask = bias.repeat_interleave(self.mha.num_heads, dim=0)
            if key_padding_mask is not None:
                mask = mask.masked_fill(
                    key_padding_mask.repeat_interleave(self.mha.num_heads, 0).unsqueeze(1), float("-inf")
                )
                key_padding_mask = None
        out, _ = self.mha(
            q, tokens, tokens, key_padding_mask=key_padding_mask, attn_mask=mask, need_weights=False
        )
        return h + out


class PhysPredictor(nn.Module):
    """Points + segmentation prior + text -> per-point material logits and normalized (log E, nu, log rho).

    forward(points (B,N,3), seg (B,N,Ds) or None, T (B,K,Dt), prompt_mask (B,K) bool, t0 (B,Dt),
            region (B,N) long: known prompt index or -1)
    -> dict(logits (B,N,6), reg (B,N,3), assign_logits (B,N,K) without the region bias,
            assignment (B,N,K) with it).
    """

    # buffers registered in __init__ when cfg.use_retrieval (declared here for the type checker)
    ret_keys: torch.Tensor
    ret_vals: torch.Tensor

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        c = cfg
        dt = c.text_dim + (RET_DIM if c.use_retrieval else 0)
        if c.use_retrieval:
            self.register_buffer("ret_keys", torch.zeros(max(c.n_ret_keys, 1), c.text_dim))
            self.register_buffer("ret_vals", torch.zeros(max(c.n_ret_keys, 1), RET_DIM - 1))
        self.point_mlp = nn.Sequential(
            nn.Linear(3, 64),
            nn.GELU(),
            nn.Linear(64, c.point_dim),
            nn.GELU(),
            nn.Linear(c.point_dim, c.point_dim),
        )
        dh = c.point_dim + (c.seg_dim if c.use_seg_prior else 0)
        self.phi = nn.Linear(dh, c.align_dim, bias=False)
        self.psi = nn.Linear(dt, c.align_dim, bias=False)
        self.W = nn.Linear(dt, dh, bias=False)
        self.inp = nn.Sequential(nn.LayerNorm(dh), nn.Linear(dh, c.d_model))
        self.txt = nn.Sequential(nn.LayerNorm(dt), nn.Linear(dt, c.d_model))
        self.ca_global = _CrossAttn(c.d_model, c.heads, c.dropout)
        self.ca_part = _CrossAttn(c.d_model, c.heads, c.dropout)
        layer = nn.TransformerEncoderLayer(
            c.d_model,
            c.enc_heads,
            c.ff_mult * c.d_model,
            c.dropout,
            activation="gelu",
            batch_first=True,
            norm_first=True,
        )
        self.encoder = nn.TransformerEncoder(layer, c.layers, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(c.d_model)
        self.cls_head = nn.Sequential(
            nn.Linear(c.d_model, c.d_model), nn.GELU(), nn.Linear(c.d_model, N_MATERIALS)
        )
        self.reg_head = nn.Sequential(nn.Linear(c.d_model, c.d_model), nn.GELU(), nn.Linear(c.d_model, 3))

    def set_retrieval(self, keys: torch.Tensor, vals: torch.Tensor) -> None:
        """keys (n, text_dim) L2-normalized name embeddings; vals (n, RET_DIM - 1) their properties."""
        self.ret_keys.copy_(keys)
        self.ret_vals.copy_(vals)

    def retrieve(self, T: torch.Tensor) -> torch.Tensor:
        """(..., Dt) -> (..., Dt + RET_DIM): text, soft-retrieved material properties, max similarity."""
        sims = T @ self.ret_keys.t()
        w = torch.softmax(sims / self.cfg.ret_temp, dim=-1)
        return torch.cat([T, w @ self.ret_vals, sims.max(-1, keepdim=True).values], dim=-1)

    def region_bias(self, region: torch.Tensor, K: int) -> torch.Tensor:
        """(B,N) known prompt index or -1 -> (B,N,K) additive logit bias."""
        known = region >= 0
        onehot = F.one_hot(region.clamp(min=0), K).to(torch.float32)
        return onehot * known.unsqueeze(-1).to(torch.float32) * self.cfg.region_bias

    def forward(self, points, seg, T, prompt_mask, t0, region):
        c = self.cfg
        B, N, _ = points.shape
        K = T.shape[1]
        fp = self.point_mlp(points)
        H = torch.cat([seg, fp], dim=-1) if c.use_seg_prior else fp
        if c.use_retrieval:
            T, t0 = self.retrieve(T), self.retrieve(t0)
        if not c.use_text:
            T = torch.zeros_like(T)
            t0 = torch.zeros_like(t0)
        pad = ~prompt_mask  # (B,K) True where padded
        bias = self.region_bias(region, K)
        # Soft assignment: S = (H Phi)(T Psi)^T / tau (cosine in the alignment space), A = softmax_row.
        q = F.normalize(self.phi(H), dim=-1)
        kk = F.normalize(self.psi(T), dim=-1)
        S = (q @ kk.transpose(1, 2)) / c.tau
        S = S.masked_fill(pad.unsqueeze(1), -1e4)
        A = torch.softmax(S + bias, dim=-1)
        if c.use_assignment and c.use_text:
            H = H + A @ self.W(T)
        h = self.inp(H)
        if c.use_cross_attn:
            tp = self.txt(T)
            tg = self.txt(t0).unsqueeze(1)
            if c.dual_stage:
                h = self.ca_global(h, tg)
                h = self.ca_part(h, tp, key_padding_mask=pad, bias=bias)
            else:
                toks = torch.cat([tg, tp], dim=1)
                pad2 = torch.cat([torch.zeros_like(pad[:, :1]), pad], dim=1)
                bias2 = torch.cat([torch.zeros_like(bias[..., :1]), bias], dim=-1)
                h = self.ca_part(h, toks, key_padding_mask=pad2, bias=bias2)
        z = self.norm(self.encoder(h))
        return {"logits": self.cls_head(z), "reg": self.reg_head(z), "assign_logits": S, "assignment": A}


def retrieval_table(encoder) -> tuple[torch.Tensor, torch.Tensor]:
    """Embeddings of every material name/synonym and their scaled typical properties + tag one-hot."""
    import math

    from app.predictor.materials_table import TABLE, lookup_names

    names = lookup_names()
    keys = torch.from_numpy(encoder.encode([n for n, _ in names]))
    vals = []
    for _, i in names:
        m = TABLE[i]
        E, nu, rho = m.center()
        oh = [0.0] * N_MATERIALS
        oh[m.tag_id] = 1.0
        vals.append([(math.log10(E) - 8.0) / 2.5, (nu - 0.33) / 0.08, (math.log10(rho) - 3.0) / 0.5, *oh])
    return keys, torch.tensor(vals, dtype=torch.float32)


@dataclass
class Normalizer:
    """Target normalization of (log10 E, nu, log10 rho)."""

    mean: list[float] = field(default_factory=lambda: [8.0, 0.33, 3.0])
    std: list[float] = field(default_factory=lambda: [2.5, 0.08, 0.5])

    def encode(self, v: torch.Tensor) -> torch.Tensor:
        return (v - v.new_tensor(self.mean)) / v.new_tensor(self.std)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        return z * z.new_tensor(self.std) + z.new_tensor(self.mean)

"""Part-level physics supervision (paper Sec. 3.2).

All functions take per-point tensors: pred_reg / target (B,N,3) normalized (log10 E, nu, log10 rho),
logits (B,N,6), labels (B,N) material ids, part (B,N) part ids, points (B,N,3).

Choices the paper leaves open, made here:
- wave speeds enter L_smooth as log10 c (m/s), so a steel part and a jelly part weigh alike;
  w_ij = 1/||x_i-x_j||^2 is divided by its mean over the graph's edges (scale-free);
- the contrast embedding e = norm([log mu, log K]) is centred with the training mean before the
  l2-normalization (otherwise every e points almost the same way); negatives are points of a
  part whose true (E, nu) differ (two parts of one material are not pushed apart).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F

from app.predictor.model import Normalizer, knn_indices


@dataclass
class LossWeights:
    reg: float = 1.0
    cls: float = 0.3
    assign: float = 0.1
    smooth: float = 0.02
    con: float = 5e-4
    margin: float = 0.2
    knn: int = 8
    n_triplets: int = 64

    def to_dict(self) -> dict:
        return asdict(self)


def task_terms(pred_reg, target, logits, labels, valid=None):
    """(smooth-L1 regression, cross-entropy), means over valid points."""
    reg = F.smooth_l1_loss(pred_reg, target, reduction="none").sum(-1)
    ce = F.cross_entropy(logits.transpose(1, 2), labels.long(), reduction="none")
    if valid is None:
        return reg.mean(), ce.mean()
    v = valid.to(reg.dtype)
    n = v.sum().clamp(min=1)
    return (reg * v).sum() / n, (ce * v).sum() / n


def _physical(pred_reg, norm: Normalizer):
    v = norm.decode(pred_reg)
    logE, nu, logrho = v[..., 0], v[..., 1].clamp(-0.9, 0.49), v[..., 2]
    return logE, nu, logrho


def wave_speeds_log10(logE, nu, logrho):
    """log10 c_p, log10 c_s (m/s) from log10 E (Pa), nu, log10 rho (kg/m^3)."""
    fp = torch.log10((1 - nu) / ((1 + nu) * (1 - 2 * nu)))
    fs = torch.log10(1.0 / (2 * (1 + nu)))
    return 0.5 * (logE - logrho + fp), 0.5 * (logE - logrho + fs)


def smooth_loss(pred_reg, points, part, norm: Normalizer, k: int = 8, idx=None):
    """Within-part wave-speed smoothness on a kNN graph, w_ij = 1/||x_i - x_j||^2 (mean-normalized)."""
    if idx is None:
        idx = knn_indices(points, k + 1)[..., 1:]
    B, N, kk = idx.shape
    cp, cs = wave_speeds_log10(*_physical(pred_reg, norm))
    flat = idx.reshape(B, N * kk)

    def nb(t):
        return torch.gather(t, 1, flat).reshape(B, N, kk)

    same = nb(part.long()) == part.long().unsqueeze(-1)
    xj = torch.gather(points, 1, flat.unsqueeze(-1).expand(-1, -1, 3)).reshape(B, N, kk, 3)
    d2 = ((xj - points.unsqueeze(2)) ** 2).sum(-1).clamp(min=1e-8)
    w = 1.0 / d2
    s = same.to(w.dtype)
    nE = s.sum().clamp(min=1)
    w = w / ((w * s).sum() / nE).clamp(min=1e-12)
    diff = (nb(cp) - cp.unsqueeze(-1)) ** 2 + (nb(cs) - cs.unsqueeze(-1)) ** 2
    return (w * diff * s).sum() / nE


def contrast_loss(pred_reg, part, target_phys, norm: Normalizer, center, margin=0.2, n=64, gen=None):
    """Triplet loss on e = norm([log mu, log K] - center); anchor/positive same part, negative another
    part with different true (E, nu). target_phys: (B,N,3) true (log10 E, nu, log10 rho)."""
    logE, nu, _ = _physical(pred_reg, norm)
    lmu = logE - torch.log10(2 * (1 + nu))
    lK = logE - torch.log10(3 * (1 - 2 * nu))
    e = F.normalize(torch.stack([lmu, lK], -1) - lmu.new_tensor(center), dim=-1)
    B, N = part.shape
    dev = pred_reg.device
    a = torch.randint(0, N, (B, n), device=dev, generator=gen)
    # candidates: random points; choose positives among same part, negatives among different-valued parts
    cand = torch.randint(0, N, (B, n, 16), device=dev, generator=gen)
    pa = torch.gather(part, 1, a)
    pc = torch.gather(part, 1, cand.reshape(B, -1)).reshape(B, n, 16)
    tE = target_phys[..., 0]
    tn = target_phys[..., 1]
    ta_E, ta_n = torch.gather(tE, 1, a), torch.gather(tn, 1, a)
    tc_E = torch.gather(tE, 1, cand.reshape(B, -1)).reshape(B, n, 16)
    tc_n = torch.gather(tn, 1, cand.reshape(B, -1)).reshape(B, n, 16)
    is_pos = pc == pa.unsqueeze(-1)
    is_neg = (pc != pa.unsqueeze(-1)) & (
        ((tc_E - ta_E.unsqueeze(-1)).abs() > 0.05) | ((tc_n - ta_n.unsqueeze(-1)).abs() > 0.01)
    )
    pi = torch.argmax(is_pos.to(torch.int8), -1)
    ni = torch.argmax(is_neg.to(torch.int8), -1)
    ok = is_pos.any(-1) & is_neg.any(-1)
    if not bool(ok.any()):
        return pred_reg.sum() * 0.0
    p = torch.gather(cand, 2, pi.unsqueeze(-1)).squeeze(-1)
    q = torch.gather(cand, 2, ni.unsqueeze(-1)).squeeze(-1)

    def g(i):
        return torch.gather(e, 1, i.unsqueeze(-1).expand(-1, -1, 2))

    ea, ep, en = g(a), g(p), g(q)
    lt = F.relu(((ea - ep) ** 2).sum(-1) - ((ea - en) ** 2).sum(-1) + margin)
    return (lt * ok).sum() / ok.sum().clamp(min=1)


def assign_loss(assign_logits, part, valid=None):
    """CE between softmax_k(s_ik) (no region bias) and the point's prompt index."""
    ce = F.cross_entropy(assign_logits.transpose(1, 2), part.long(), reduction="none")
    if valid is None:
        return ce.mean()
    v = valid.to(ce.dtype)
    return (ce * v).sum() / v.sum().clamp(min=1)


def total_loss(out, batch, w: LossWeights, norm: Normalizer, center, use_assign=True, gen=None):
    """Weighted sum and the individual terms (floats) for logging."""
    reg, ce = task_terms(out["reg"], batch["target"], out["logits"], batch["labels"])
    terms = {"reg": reg, "cls": ce}
    loss = w.reg * reg + w.cls * ce
    if w.smooth > 0:
        sm = smooth_loss(out["reg"], batch["points"], batch["part"], norm, w.knn, idx=batch.get("knn"))
        terms["smooth"] = sm
        loss = loss + w.smooth * sm
    if w.con > 0:
        cl = contrast_loss(
            out["reg"], batch["part"], batch["target_phys"], norm, center, w.margin, w.n_triplets, gen
        )
        terms["con"] = cl
        loss = loss + w.con * cl
    if w.assign > 0 and use_assign:
        al = assign_loss(out["assign_logits"], batch["part"], batch.get("assign_valid"))
        terms["assign"] = al
        loss = loss + w.assign * al
    return loss, {k: float(v.detach()) for k, v in terms.items()}

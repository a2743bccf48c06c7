"""Model and losses on toy batches (tiny config, random text embeddings; seconds)."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from app.predictor.losses import (  # noqa: E402
    LossWeights,
    assign_loss,
    contrast_loss,
    smooth_loss,
    task_terms,
    total_loss,
)
from app.predictor.model import (  # noqa: E402
    ModelConfig,
    Normalizer,
    PhysPredictor,
    SegConfig,
    SegPriorEncoder,
    proto_contrast_loss,
)

B, N, K, DT = 3, 48, 3, 384
torch.set_num_threads(1)


def tiny_cfg(**kw) -> ModelConfig:
    base = dict(
        point_dim=16, seg_dim=16, align_dim=16, d_model=32, heads=8, enc_heads=4, layers=1, n_points=N
    )
    base.update(kw)
    return ModelConfig(**base)


def toy_batch(seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    pts = torch.rand(B, N, 3, generator=g) * 2 - 1
    part = (pts[..., 0] > 0).long() + (pts[..., 1] > 0.3).long()  # 3 spatial parts
    T = torch.nn.functional.normalize(torch.randn(B, K, DT, generator=g), dim=-1)
    t0 = torch.nn.functional.normalize(torch.randn(B, DT, generator=g), dim=-1)
    mask = torch.ones(B, K, dtype=torch.bool)
    mask[0, 2] = False  # sample 0 has two prompts only
    part[0] = part[0].clamp(max=1)
    target_phys = torch.stack([part * 2.0 + 5.0, 0.25 + 0.05 * part, 3.0 + 0.1 * part], -1).float()
    labels = part.clone()
    return pts, part, T, t0, mask, target_phys, labels


def _forward(model, region=None):
    pts, part, T, t0, mask, *_ = toy_batch()
    seg = torch.randn(B, N, model.cfg.seg_dim)
    region = torch.full((B, N), -1) if region is None else region
    return model(pts, seg, T, mask, t0, region), part, mask


def test_forward_shapes_and_assignment_rows():
    torch.manual_seed(0)
    model = PhysPredictor(tiny_cfg())
    out, part, mask = _forward(model)
    assert out["logits"].shape == (B, N, 6)
    assert out["reg"].shape == (B, N, 3)
    assert out["assignment"].shape == (B, N, K)
    np.testing.assert_allclose(out["assignment"].sum(-1).detach().numpy(), 1.0, atol=1e-5)
    assert float(out["assignment"][0, :, 2].max().detach()) < 1e-6  # a padded prompt gets no weight
    assert torch.isfinite(out["reg"]).all() and torch.isfinite(out["logits"]).all()


@pytest.mark.parametrize(
    "flags",
    [
        dict(use_cross_attn=False),
        dict(dual_stage=False),
        dict(use_assignment=False),
        dict(use_seg_prior=False),
        dict(use_text=False, use_cross_attn=False),
    ],
)
def test_ablation_variants_run(flags):
    model = PhysPredictor(tiny_cfg(**flags))
    out, _, _ = _forward(model)
    assert out["reg"].shape == (B, N, 3) and torch.isfinite(out["reg"]).all()


def test_region_bias_makes_known_points_follow_their_prompt():
    torch.manual_seed(1)
    model = PhysPredictor(tiny_cfg())
    pts, part, T, t0, mask, *_ = toy_batch()
    region = torch.full((B, N), -1)
    known = torch.arange(N) % 2 == 0
    # assign the known points to a prompt unrelated to geometry: (point index // 2) % 2
    want = (torch.arange(N) // 2) % 2
    region[:, known] = want[known]
    seg = torch.randn(B, N, 16)
    out = model(pts, seg, T, mask, t0, region)
    A = out["assignment"]
    assert (A.argmax(-1)[:, known] == want[known]).all()
    assert float(A[:, known].max(-1).values.min().detach()) > 0.99
    # the unbiased logits (supervised by L_assign) do not include the bias
    free = model(pts, seg, T, mask, t0, torch.full((B, N), -1))
    torch.testing.assert_close(free["assign_logits"], out["assign_logits"])
    # unknown points are decided by the assignment alone: same as without any region
    torch.testing.assert_close(A[:, ~known], free["assignment"][:, ~known])


def test_loss_terms_finite_and_each_decreases():
    torch.manual_seed(0)
    pts, part, T, t0, mask, target_phys, labels = toy_batch()
    norm = Normalizer()
    center = [8.5, 9.0]
    model = PhysPredictor(tiny_cfg())
    seg = torch.randn(B, N, 16)
    region = torch.full((B, N), -1)
    batch = {
        "points": pts,
        "part": part,
        "labels": labels,
        "target_phys": target_phys,
        "target": norm.encode(target_phys),
    }

    def terms():
        out = model(pts, seg, T, mask, t0, region)
        reg, ce = task_terms(out["reg"], batch["target"], out["logits"], labels)
        return {
            "task": reg + 0.3 * ce,
            "smooth": smooth_loss(out["reg"], pts, part, norm, k=6),
            "con": contrast_loss(
                out["reg"], part, target_phys, norm, center, n=32, gen=torch.Generator().manual_seed(0)
            ),
            "assign": assign_loss(out["assign_logits"], part),
        }

    first = terms()
    for v in first.values():
        assert torch.isfinite(v)
    loss, logged = total_loss(model(pts, seg, T, mask, t0, region), batch, LossWeights(), norm, center)
    assert np.isfinite(float(loss)) and set(logged) == {"reg", "cls", "smooth", "con", "assign"}
    for name in ("task", "smooth", "con", "assign"):
        m = PhysPredictor(tiny_cfg())
        m.load_state_dict(model.state_dict())
        opt = torch.optim.Adam(m.parameters(), lr=3e-3)
        model_ref = model
        model = m
        start = terms()[name].item()
        for _ in range(15):
            opt.zero_grad()
            terms()[name].backward()
            opt.step()
        end = terms()[name].item()
        model = model_ref
        assert end < start or end < 1e-6, (name, start, end)


def test_smooth_loss_zero_for_constant_parts_and_ignores_part_jumps():
    norm = Normalizer()
    pts, part, *_ = toy_batch()
    v = torch.stack(
        [part * 3.0 + 4.0, torch.full_like(part, 0.3, dtype=torch.float32), part * 0.5 + 3.0], -1
    ).float()
    assert float(smooth_loss(norm.encode(v), pts, part, norm)) < 1e-8  # jumps only across parts
    noisy = v.clone()
    noisy[..., 0] += torch.randn(B, N) * 0.5
    assert float(smooth_loss(norm.encode(noisy), pts, part, norm)) > 1e-3


def test_seg_prior_shapes_and_pretraining_loss_decreases():
    torch.manual_seed(0)
    pts, part, *_ = toy_batch()
    seg = SegPriorEncoder(SegConfig(out_dim=16, hidden=16, knn=8))
    f = seg(pts)
    assert f.shape == (B, N, 16)
    np.testing.assert_allclose(f.norm(dim=-1).detach().numpy(), 1.0, atol=1e-5)
    opt = torch.optim.Adam(seg.parameters(), lr=3e-3)
    start = float(proto_contrast_loss(seg(pts), part))
    for _ in range(30):
        opt.zero_grad()
        proto_contrast_loss(seg(pts), part).backward()
        opt.step()
    assert float(proto_contrast_loss(seg(pts), part)) < start

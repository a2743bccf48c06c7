"""Training: segmentation-prior pre-training, then the predictor (AdamW, cosine decay, early stopping).

Checkpoint format (torch.save dict): ``model`` state dict, ``model_config``, ``seg`` state dict,
``seg_config``, ``normalizer`` (mean, std), ``contrast_center``, ``text_encoder`` name, ``history``.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from app.predictor.dataset import MAX_PARTS, Dataset, load_or_generate
from app.predictor.encoders import default_text_encoder
from app.predictor.infer import stratified_subset  # the point draw that inference uses too
from app.predictor.losses import LossWeights, total_loss
from app.predictor.model import (
    ModelConfig,
    Normalizer,
    PhysPredictor,
    SegConfig,
    SegPriorEncoder,
    knn_indices,
    proto_contrast_loss,
    retrieval_table,
)


@dataclass
class TrainConfig:
    seed: int = 0
    lr: float = 3e-4
    weight_decay: float = 0.01
    batch: int = 32
    max_epochs: int = 80  # the shipped checkpoint's recipe: 80 x 80 = 6400 steps
    samples_per_epoch: int = 2560  # a random subset of the train split each epoch
    patience: int = 10
    min_delta: float = 1e-4
    max_minutes: float = 45.0  # wall-clock budget; stops early and keeps the best checkpoint
    val_samples: int = 256
    seg_steps: int = 1500
    seg_batch: int = 16
    p_global_only: float = 0.15  # part prompts replaced by the global prompt
    p_region_full: float = 0.45
    p_region_partial: float = 0.2  # the rest: no region (assignment alone decides)
    text_noise: float = 0.01
    threads: int = 1  # one thread: on a shared machine two oversubscribe and run many times slower
    device: str = "cpu"  # "cuda" for the paper configuration on a GPU
    init_model: str | None = None  # fine-tune: start from this checkpoint's weights (same config)
    weights: LossWeights = field(default_factory=LossWeights)
    model: ModelConfig = field(default_factory=ModelConfig.cpu)


# --------------------------------------------------------------------------------------------
class Data:
    """The dataset as tensors: a fixed subset of ``n_points`` points per sample (seeded), its kNN
    graph, the prompt embedding table, and (after ``attach_seg``) the frozen segmentation features."""

    def __init__(self, ds: Dataset, n_points: int, encoder=None, seed: int = 0, knn: int = 8) -> None:
        self.ds = ds
        self.n_points = n_points
        enc = encoder or default_text_encoder()
        self.emb = torch.from_numpy(enc.encode(ds.strings))  # (n_strings, Dt)
        rng = np.random.default_rng([seed, 991])
        S, P = ds.part.shape
        sub = np.stack([stratified_subset(ds.part[i], n_points, rng) for i in range(S)])
        self.points = torch.from_numpy(np.take_along_axis(ds.points, sub[..., None], 1).astype(np.float32))
        self.part = torch.from_numpy(np.take_along_axis(ds.part, sub, 1).astype(np.int64))
        self.values = torch.from_numpy(ds.values)
        self.tag = torch.from_numpy(ds.tag.astype(np.int64))
        self.prompt_idx = torch.from_numpy(ds.prompt_idx.astype(np.int64))
        self.global_idx = torch.from_numpy(ds.global_idx.astype(np.int64))
        self.n_parts = torch.from_numpy(ds.n_parts.astype(np.int64))
        chunks = []
        for s in range(0, S, 512):
            chunks.append(knn_indices(self.points[s : s + 512], knn + 1)[..., 1:].to(torch.int16))
        self.knn = torch.cat(chunks)
        self.seg: torch.Tensor | None = None

    @torch.no_grad()
    def attach_seg(self, seg: SegPriorEncoder, log=print, indices=None) -> None:
        """Compute the frozen segmentation features (all samples, or only ``indices``)."""
        t0 = time.time()
        S, n = self.points.shape[:2]
        if self.seg is None:
            self.seg = torch.zeros(S, n, seg.cfg.out_dim, dtype=torch.float16)
        idx = np.arange(S) if indices is None else np.unique(np.asarray(indices))
        for s in range(0, len(idx), 128):
            it = torch.as_tensor(idx[s : s + 128])
            dev = next(seg.parameters()).device
            self.seg[it] = seg(self.points[it].to(dev)).half().cpu()
        log(f"segmentation features for {len(idx)} samples in {time.time() - t0:.0f}s")


def train_normalizer(ds: Dataset) -> tuple[Normalizer, list[float]]:
    tr = ds.indices("train")
    m = ds.tag[tr] >= 0
    v = ds.values[tr][m].astype(np.float64)
    norm = Normalizer(mean=v.mean(0).tolist(), std=np.maximum(v.std(0), 1e-3).tolist())
    lE, nu = v[:, 0], np.clip(v[:, 1], -0.9, 0.49)
    lmu = lE - np.log10(2 * (1 + nu))
    lK = lE - np.log10(3 * (1 - 2 * nu))
    return norm, [float(lmu.mean()), float(lK.mean())]


def make_batch(
    data: Data,
    idx,
    n_points: int,
    rng: np.random.Generator,
    tc: TrainConfig | None,
    mode: dict | None = None,
    augment: bool = True,
) -> dict:
    """Batch tensors for samples ``idx``.

    mode (evaluation): {"region": "full"|"partial"|"none", "prompts": "part"|"global"}; None draws
    the training mixture from tc. Returns points, labels, part, target_phys, T, prompt_mask, t0,
    region, assign_valid, knn, T_idx (the string index of each prompt slot).
    """
    B = len(idx)
    idx_t = torch.as_tensor(np.asarray(idx), dtype=torch.long)
    pts = data.points[idx_t]
    part = data.part[idx_t]
    vals = data.values[idx_t]  # (B, MAXP, 3)
    tags = data.tag[idx_t]
    target_phys = torch.gather(vals, 1, part.unsqueeze(-1).expand(-1, -1, 3))
    labels = torch.gather(tags, 1, part)
    k = data.n_parts[idx_t]
    pidx = data.prompt_idx[idx_t].clamp(min=0)
    T = data.emb[pidx]  # (B, MAXP, Dt)
    t_idx = pidx.clone()  # the string index behind each prompt slot
    mask = torch.arange(MAX_PARTS).unsqueeze(0) < k.unsqueeze(1)
    t0 = data.emb[data.global_idx[idx_t]]
    region = torch.full((B, n_points), -1, dtype=torch.long)
    assign_valid = torch.ones(B, n_points, dtype=torch.bool)
    for b in range(B):
        if mode is None:
            assert tc is not None, "make_batch: tc is required when mode is None"
            gl = rng.random() < tc.p_global_only
            r = rng.random()
            reg = (
                "full"
                if r < tc.p_region_full
                else ("partial" if r < tc.p_region_full + tc.p_region_partial else "none")
            )
        else:
            gl = mode.get("prompts", "part") == "global"
            reg = mode.get("region", "full")
        if gl:  # every part described by the global prompt (a mesh without part prompts)
            T[b, :] = t0[b]
            t_idx[b, :] = data.global_idx[idx_t[b]]
        if reg == "full":
            region[b] = part[b]
        elif reg == "partial":
            known = torch.from_numpy(rng.random(int(k[b])) < 0.5)
            region[b] = torch.where(known[part[b]], part[b], torch.full_like(part[b], -1))
        if gl:
            assign_valid[b] = False  # identical prompts: no assignment target
    if tc is not None and tc.text_noise > 0 and mode is None and augment:
        T = torch.nn.functional.normalize(T + tc.text_noise * torch.randn(T.shape, generator=None), dim=-1)
        t0 = torch.nn.functional.normalize(t0 + tc.text_noise * torch.randn(t0.shape), dim=-1)
    out = {
        "points": pts,
        "labels": labels,
        "part": part,
        "target_phys": target_phys,
        "T": T,
        "prompt_mask": mask,
        "t0": t0,
        "region": region,
        "assign_valid": assign_valid,
        "knn": data.knn[idx_t].long(),
        "T_idx": t_idx,
    }
    if data.seg is not None:
        out["seg"] = data.seg[idx_t].float()
    return out


def to_device(batch: dict, device) -> dict:
    return {k: v.to(device) for k, v in batch.items()}


def run_model(model: PhysPredictor, seg: SegPriorEncoder | None, batch: dict, norm: Normalizer) -> dict:
    s = batch.get("seg")
    if model.cfg.use_seg_prior and s is None:
        assert seg is not None, "run_model: the model uses a segmentation prior but seg is None"
        with torch.no_grad():
            s = seg(batch["points"])
    return model(batch["points"], s, batch["T"], batch["prompt_mask"], batch["t0"], batch["region"])


# --------------------------------------------------------------------------------------------
def pretrain_seg(
    data: Data, cfg: SegConfig, steps: int, batch: int, seed: int, log=print, device: str = "cpu"
) -> SegPriorEncoder:
    """Contrastive (point-to-part-prototype) pre-training of the segmentation prior on part labels."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed + 17)
    seg = SegPriorEncoder(cfg).to(device)
    opt = torch.optim.AdamW(seg.parameters(), lr=2e-3, weight_decay=1e-4)
    tr = data.ds.indices("train")
    t0 = time.time()
    for step in range(steps):
        it = torch.as_tensor(rng.choice(tr, batch, replace=False))
        pts, lab = data.points[it].to(device), data.part[it].to(device)
        loss = proto_contrast_loss(seg(pts), lab)
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step % 50 == 0 or step == steps - 1:
            log(f"seg step {step} loss {float(loss.detach()):.4f} ({time.time() - t0:.0f}s)")
    seg.eval()
    for p in seg.parameters():
        p.requires_grad_(False)
    return seg


@torch.no_grad()
def evaluate_loss(model, seg, data, idx, tc: TrainConfig, norm, center, seed=123) -> dict:
    """Validation: task loss and metrics on fixed points and a fixed mixture of modes."""
    model.eval()
    rng = np.random.default_rng(seed)
    tot, n, acc, errs = 0.0, 0, 0.0, np.zeros(3)
    for s in range(0, len(idx), 64):
        b_idx = idx[s : s + 64]
        batch = to_device(make_batch(data, b_idx, model.cfg.n_points, rng, tc, augment=False), tc.device)
        batch["target"] = norm.encode(batch["target_phys"])
        out = run_model(model, seg, batch, norm)
        w = LossWeights(smooth=0.0, con=0.0, assign=0.0)
        loss, _ = total_loss(out, batch, w, norm, center, use_assign=False)
        tot += float(loss) * len(b_idx)
        n += len(b_idx)
        acc += float((out["logits"].argmax(-1) == batch["labels"]).float().mean()) * len(b_idx)
        pv = norm.decode(out["reg"])
        errs += (pv - batch["target_phys"]).abs().mean((0, 1)).cpu().numpy() * len(b_idx)
    model.train()
    return {"loss": tot / n, "acc": acc / n, "logE": errs[0] / n, "nu": errs[1] / n, "logrho": errs[2] / n}


def train(
    tc: TrainConfig,
    out_path: Path,
    dataset: Dataset | None = None,
    log=print,
    seg: SegPriorEncoder | None = None,
    data: Data | None = None,
) -> dict:
    """Train and save the best checkpoint to out_path. Returns the history dict."""
    torch.set_num_threads(tc.threads)
    torch.manual_seed(tc.seed)
    rng = np.random.default_rng(tc.seed)
    ds = dataset if dataset is not None else load_or_generate(tc.seed)
    mc = tc.model
    data = data or Data(ds, mc.n_points, seed=tc.seed, knn=tc.weights.knn)
    norm, center = train_normalizer(ds)
    seg_cfg = SegConfig(out_dim=mc.seg_dim, n_points=mc.n_points)
    if seg is None and mc.use_seg_prior:
        seg = pretrain_seg(data, seg_cfg, tc.seg_steps, tc.seg_batch, tc.seed, log, tc.device)
    if seg is not None:
        seg = seg.to(tc.device)
    if mc.use_seg_prior and data.seg is None:
        assert seg is not None  # pre-trained above when missing
        data.attach_seg(seg, log)
    if mc.use_retrieval:
        keys, vals = retrieval_table(default_text_encoder())
        mc = replace(mc, n_ret_keys=len(keys))
        model = PhysPredictor(mc)
        model.set_retrieval(keys, vals)
    else:
        model = PhysPredictor(mc)
    if tc.init_model:
        ck = torch.load(Path(tc.init_model), map_location="cpu", weights_only=False)
        model.load_state_dict(_float32(ck["model"]))
        log(f"weights taken from {tc.init_model}")
    model = model.to(tc.device)
    opt = torch.optim.AdamW(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    steps_per_epoch = max(1, tc.samples_per_epoch // tc.batch)
    total_steps = steps_per_epoch * tc.max_epochs
    t_start = time.time()

    def lr_factor(step: int) -> float:
        # cosine decay over whichever ends first: the epochs or the wall-clock budget
        frac = max(step / total_steps, (time.time() - t_start) / (60.0 * tc.max_minutes))
        return 0.5 * (1 + math.cos(math.pi * min(frac, 1.0)))

    sched = torch.optim.lr_scheduler.LambdaLR(opt, lr_factor)
    tr = ds.indices("train")
    val = ds.indices("val")[: tc.val_samples]
    best, best_epoch, bad = float("inf"), -1, 0
    hist: dict[str, Any] = {
        "epochs": [],
        "config": {
            "train": {k: v for k, v in asdict(tc).items() if k not in ("model", "weights")},
            "model": mc.to_dict(),
            "weights": tc.weights.to_dict(),
        },
    }
    stop_reason = "max_epochs"
    for epoch in range(tc.max_epochs):
        model.train()
        perm = rng.permutation(tr)[: steps_per_epoch * tc.batch]
        agg: dict[str, float] = {}
        for s in range(steps_per_epoch):
            b_idx = perm[s * tc.batch : (s + 1) * tc.batch]
            batch = to_device(make_batch(data, b_idx, mc.n_points, rng, tc), tc.device)
            batch["target"] = norm.encode(batch["target_phys"])
            out = run_model(model, seg, batch, norm)
            loss, terms = total_loss(
                out, batch, tc.weights, norm, center, use_assign=mc.use_assignment and mc.use_text
            )
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            sched.step()
            for kk, v in terms.items():
                agg[kk] = agg.get(kk, 0.0) + v / steps_per_epoch
        vm = evaluate_loss(model, seg, data, val, tc, norm, center)
        el = time.time() - t_start
        rec = {"epoch": epoch + 1, "train": agg, "val": vm, "wall_s": el, "lr": sched.get_last_lr()[0]}
        hist["epochs"].append(rec)
        improved = vm["loss"] < best - tc.min_delta
        log(
            f"epoch {epoch + 1} {el:.0f}s train "
            + " ".join(f"{k}={v:.4f}" for k, v in agg.items())
            + f" | val loss={vm['loss']:.4f} acc={vm['acc']:.3f} logE={vm['logE']:.3f} nu={vm['nu']:.4f} "
            f"logrho={vm['logrho']:.3f}" + (" *" if improved else "")
        )
        if improved:
            best, best_epoch, bad = vm["loss"], epoch + 1, 0
            save_checkpoint(out_path, model, seg, norm, center, hist)
        else:
            bad += 1
            if bad >= tc.patience:
                stop_reason = "early_stopping"
                break
        if el + el / (epoch + 1) > tc.max_minutes * 60.0:
            stop_reason = "time_budget"
            break
    hist["best_epoch"], hist["best_val_loss"], hist["stop_reason"] = best_epoch, best, stop_reason
    hist["wall_s"] = time.time() - t_start
    # re-save with the final history (weights of the best epoch)
    ck = torch.load(out_path, map_location="cpu", weights_only=False)
    ck["history"] = hist
    _atomic_torch_save(ck, out_path)
    return hist


def _atomic_torch_save(obj, path: Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def save_checkpoint(path: Path, model, seg, norm: Normalizer, center, hist) -> None:
    ck = {
        "format": "physchoreo-predictor-1",
        "model": {k: (v.half() if v.is_floating_point() else v).cpu() for k, v in model.state_dict().items()},
        "model_config": model.cfg.to_dict(),
        "seg": None if seg is None else {k: v.half().cpu() for k, v in seg.state_dict().items()},
        "seg_config": None if seg is None else asdict(seg.cfg),
        "normalizer": {"mean": norm.mean, "std": norm.std},
        "contrast_center": center,
        "text_encoder": "all-minilm-l6-v2",
        "history": hist,
    }
    _atomic_torch_save(ck, path)


def _float32(state: dict) -> dict:
    """A state dict with its floating-point tensors as float32."""
    return {k: v.float() if v.is_floating_point() else v for k, v in state.items()}


def load_checkpoint(path: Path):
    """(model, seg, normalizer, checkpoint dict), models in eval mode, float32."""
    ck = torch.load(Path(path), map_location="cpu", weights_only=False)
    cfg = dict(ck["model_config"])
    cfg.setdefault("use_retrieval", False)  # checkpoints from before the retrieval feature
    mc = ModelConfig(**cfg)
    model = PhysPredictor(mc)
    model.load_state_dict(_float32(ck["model"]))
    model.eval()
    seg = None
    if ck.get("seg") is not None:
        seg = SegPriorEncoder(SegConfig(**ck["seg_config"]))
        seg.load_state_dict({k: v.float() for k, v in ck["seg"].items()})
        seg.eval()
    norm = Normalizer(**ck["normalizer"])
    return model, seg, norm, ck


def write_json(path: Path, obj) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    tmp.write_text(json.dumps(obj, indent=2))
    os.replace(tmp, path)

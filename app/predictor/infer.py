"""The trained predictor run in numpy, for inference: no torch import in the process.

``app.predictor.model`` defines the network in torch for training; this module runs the same
forward pass (eval mode: no dropout) with numpy on one object at a time, so ``predict_object``
can start without paying torch's import (seconds) and its first-call set-up. The weights come
from an ``.npz`` copy of the checkpoint's tensors kept in the predictor's cache folder, keyed by
a hash of the checkpoint file: the first process that meets a new checkpoint converts it (that
one imports torch); every later process reads the ``.npz``. ``tests/app/test_predictor_infer.py``
checks it against the torch modules.

The default for inference: ``predict_object`` runs this network whenever ``supported`` accepts
the checkpoint's (every setting and every weight tensor is one this module implements), else the
torch modules; ``PHYSCHOREO_PREDICTOR_BACKEND=torch`` asks for the torch modules. Training always
uses torch. The two agree to ~1e-5: the segmentation prior's kNN is defined exactly (float64
squared distances, ties broken by the lower index; ``knn_indices`` here and ``model.knn_indices``
implement the same rule), so both pick the same neighbours even on lattice points, where many
distances tie.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

_LOCK = threading.Lock()
_NETS: dict[tuple[str, float, int], tuple] = {}
#: Layout version of the converted weights file (bumped when what it stores changes).
ARRAYS_FORMAT = 1
LN_EPS = 1e-5  # torch.nn.LayerNorm's default, used by every LayerNorm of the model


def backend() -> str:
    """ "numpy" (default) or "torch", from $PHYSCHOREO_PREDICTOR_BACKEND ("torch" selects torch;
    anything else, or unset, the numpy network where ``supported`` accepts the checkpoint)."""
    b = os.environ.get("PHYSCHOREO_PREDICTOR_BACKEND", "numpy").strip().lower()
    return "torch" if b == "torch" else "numpy"


# ---------------------------------------------------------------------------------- building blocks
def _erf(x: np.ndarray) -> np.ndarray:
    from scipy.special import erf

    return erf(x)


def gelu(x: np.ndarray) -> np.ndarray:
    """The exact (erf) GELU of torch.nn.GELU()."""
    return (0.5 * x * (1.0 + _erf(x * np.float32(1.0 / math.sqrt(2.0))))).astype(np.float32)


def layer_norm(x: np.ndarray, w: np.ndarray, b: np.ndarray, eps: float = LN_EPS) -> np.ndarray:
    mu = x.mean(-1, keepdims=True)
    d = x - mu
    var = (d * d).mean(-1, keepdims=True)
    return d / np.sqrt(var + np.float32(eps)) * w + b


def linear(x: np.ndarray, w: np.ndarray, b: np.ndarray | None = None) -> np.ndarray:
    y = x @ w.T
    return y if b is None else y + b


def l2_normalize(x: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    n = np.sqrt((x * x).sum(-1, keepdims=True))
    return x / np.maximum(n, np.float32(eps))


def softmax(z: np.ndarray) -> np.ndarray:
    z = z - z.max(-1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(-1, keepdims=True)


def knn_indices(x: np.ndarray, k: int) -> np.ndarray:
    """(N, 3) -> (N, k) indices of the k nearest points, self first: the rule of
    ``model.knn_indices`` step for step (float64 squared distances summed as (dx² + dy²) + dz²,
    own distance below all others, stable sort by (distance, index)), so both pick the same set."""
    x64 = np.asarray(x, np.float64)
    d2 = np.zeros((len(x64), len(x64)), np.float64)
    for c in range(x64.shape[-1]):
        dc = x64[:, c, None] - x64[None, :, c]
        d2 = d2 + dc * dc
    np.fill_diagonal(d2, -1.0)
    k = min(k, len(x64))
    return np.argsort(d2, axis=1, kind="stable")[:, :k]


def stratified_subset(
    part: np.ndarray, n: int, rng: np.random.Generator, min_per_part: int = 8
) -> np.ndarray:
    """n indices into part (P,): at least min_per_part of every part (when it has them), the rest
    at random. Training draws its points with it too (``app.predictor.train``)."""
    P = len(part)
    if n >= P:
        return rng.permutation(P)[:n]
    perm = rng.permutation(P)
    keep = np.zeros(P, dtype=bool)
    for k in np.unique(part):
        idx = perm[part[perm] == k][:min_per_part]
        keep[idx] = True
    chosen = list(np.nonzero(keep)[0][:n])
    rest = perm[~keep[perm]][: n - len(chosen)]
    out = np.concatenate([np.asarray(chosen, dtype=np.int64), rest.astype(np.int64)])
    return rng.permutation(out)


# ---------------------------------------------------------------------------------- the network
@dataclass
class NormArrays:
    """The target normalizer (model.Normalizer) without torch: mean/std as lists."""

    mean: list[float]
    std: list[float]

    def decode(self, z: np.ndarray) -> np.ndarray:
        return z * np.asarray(self.std, z.dtype) + np.asarray(self.mean, z.dtype)


class NumpyPredictor:
    """model.PhysPredictor and model.SegPriorEncoder in eval mode, from their state dicts as numpy
    float32 arrays (``w``: the predictor's, ``s``: the segmentation prior's, or None)."""

    def __init__(self, cfg: dict, w: dict[str, np.ndarray], seg_cfg: dict | None, s: dict | None):
        from types import SimpleNamespace

        self.cfg = SimpleNamespace(**cfg)
        self.seg_cfg = SimpleNamespace(**seg_cfg) if seg_cfg is not None else None
        self.w = {k: np.ascontiguousarray(v, dtype=np.float32) for k, v in w.items()}
        self.s = None if s is None else {k: np.ascontiguousarray(v, dtype=np.float32) for k, v in s.items()}
        #: None, or why this module cannot run the network (``supported``); set by ``load_numpy``.
        self.unsupported: str | None = None

    # -- segmentation prior
    def _mlp2(self, prefix: str, x: np.ndarray, p: dict) -> np.ndarray:
        h = gelu(linear(x, p[prefix + ".0.weight"], p[prefix + ".0.bias"]))
        return linear(h, p[prefix + ".2.weight"], p[prefix + ".2.bias"])

    def _edge(self, name: str, f: np.ndarray, x: np.ndarray, idx: np.ndarray) -> np.ndarray:
        s = self.s
        assert s is not None
        nf = f[idx]  # (N, k, C)
        nx = x[idx] - x[:, None, :]
        fi = np.broadcast_to(f[:, None, :], nf.shape)
        e = np.concatenate([fi, nf - f[:, None, :], nx], axis=-1)
        return self._mlp2(name, e, s).max(axis=1)

    def seg(self, x: np.ndarray) -> np.ndarray:
        """(N, 3) normalized points -> (N, seg out_dim) L2-normalized part features."""
        s, sc = self.s, self.seg_cfg
        assert s is not None and sc is not None
        idx = knn_indices(x, int(sc.knn))
        f = self._mlp2("mlp1", x, s)
        f1 = self._edge("edge", f, x, idx)
        f2 = self._edge("edge2", f1, x, idx)
        g = np.broadcast_to(f2.max(axis=0, keepdims=True), f2.shape)
        return l2_normalize(self._mlp2("out", np.concatenate([x, f1, f2, g], axis=-1), s))

    # -- predictor
    def _mha(self, prefix: str, q_in: np.ndarray, kv: np.ndarray, heads: int, bias=None) -> np.ndarray:
        """nn.MultiheadAttention (batch_first, eval) of queries (N, d) over tokens (K, d); bias
        (N, K) additive, the same for every head."""
        w = self.w
        d = q_in.shape[-1]
        wi, bi = w[prefix + ".in_proj_weight"], w[prefix + ".in_proj_bias"]
        q = linear(q_in, wi[:d], bi[:d])
        k = linear(kv, wi[d : 2 * d], bi[d : 2 * d])
        v = linear(kv, wi[2 * d :], bi[2 * d :])
        hd = d // heads
        N, K = len(q), len(k)
        qh = q.reshape(N, heads, hd).transpose(1, 0, 2)  # (h, N, hd)
        kh = k.reshape(K, heads, hd).transpose(1, 0, 2)
        vh = v.reshape(K, heads, hd).transpose(1, 0, 2)
        z = (qh @ kh.transpose(0, 2, 1)) * np.float32(1.0 / math.sqrt(hd))
        if bias is not None:
            z = z + bias[None]
        a = softmax(z) @ vh  # (h, N, hd)
        out = a.transpose(1, 0, 2).reshape(N, d)
        return linear(out, w[prefix + ".out_proj.weight"], w[prefix + ".out_proj.bias"])

    def _cross(self, prefix: str, h: np.ndarray, tokens: np.ndarray, bias=None) -> np.ndarray:
        w = self.w
        q = layer_norm(h, w[prefix + ".norm.weight"], w[prefix + ".norm.bias"])
        return h + self._mha(prefix + ".mha", q, tokens, int(self.cfg.heads), bias)

    def _encoder_layer(self, i: int, x: np.ndarray) -> np.ndarray:
        """nn.TransformerEncoderLayer(norm_first=True, activation=gelu) in eval mode."""
        w, p = self.w, f"encoder.layers.{i}."
        y = layer_norm(x, w[p + "norm1.weight"], w[p + "norm1.bias"])
        x = x + self._mha(p + "self_attn", y, y, int(self.cfg.enc_heads))
        y = layer_norm(x, w[p + "norm2.weight"], w[p + "norm2.bias"])
        y = linear(
            gelu(linear(y, w[p + "linear1.weight"], w[p + "linear1.bias"])),
            w[p + "linear2.weight"],
            w[p + "linear2.bias"],
        )
        return x + y

    def _retrieve(self, T: np.ndarray) -> np.ndarray:
        keys, vals = self.w["ret_keys"], self.w["ret_vals"]
        sims = T @ keys.T
        wt = softmax(sims / np.float32(self.cfg.ret_temp))
        return np.concatenate([T, wt @ vals, sims.max(-1, keepdims=True)], axis=-1)

    def forward(
        self, points: np.ndarray, seg: np.ndarray | None, T: np.ndarray, t0: np.ndarray, region: np.ndarray
    ) -> dict[str, np.ndarray]:
        """points (N, 3), seg (N, Ds) or None, T (K, Dt) prompt embeddings (all real), t0 (Dt,),
        region (N,) known prompt index or -1 -> logits (N, 6), reg (N, 3) normalized,
        assignment (N, K) (with the region bias)."""
        c, w = self.cfg, self.w
        f32 = np.float32
        points = np.asarray(points, f32)
        T = np.asarray(T, f32)
        t0 = np.asarray(t0, f32)[None]
        K = len(T)
        fp = linear(
            gelu(linear(points, w["point_mlp.0.weight"], w["point_mlp.0.bias"])),
            w["point_mlp.2.weight"],
            w["point_mlp.2.bias"],
        )
        fp = linear(gelu(fp), w["point_mlp.4.weight"], w["point_mlp.4.bias"])
        H = np.concatenate([seg, fp], axis=-1) if c.use_seg_prior else fp
        if c.use_retrieval:
            T, t0 = self._retrieve(T), self._retrieve(t0)
        if not c.use_text:
            T, t0 = np.zeros_like(T), np.zeros_like(t0)
        region = np.asarray(region, np.int64)
        known = region >= 0
        bias = np.zeros((len(points), K), f32)
        bias[np.nonzero(known)[0], region[known]] = f32(c.region_bias)
        q = l2_normalize(linear(H, w["phi.weight"]))
        kk = l2_normalize(linear(T, w["psi.weight"]))
        S = (q @ kk.T) / f32(c.tau)
        A = softmax(S + bias)
        if c.use_assignment and c.use_text:
            H = H + A @ linear(T, w["W.weight"])
        h = linear(layer_norm(H, w["inp.0.weight"], w["inp.0.bias"]), w["inp.1.weight"], w["inp.1.bias"])
        if c.use_cross_attn:

            def txt(t):
                return linear(
                    layer_norm(t, w["txt.0.weight"], w["txt.0.bias"]), w["txt.1.weight"], w["txt.1.bias"]
                )

            tp, tg = txt(T), txt(t0)
            if c.dual_stage:
                h = self._cross("ca_global", h, tg)
                h = self._cross("ca_part", h, tp, bias)
            else:
                toks = np.concatenate([tg, tp], axis=0)
                bias2 = np.concatenate([np.zeros_like(bias[:, :1]), bias], axis=-1)
                h = self._cross("ca_part", h, toks, bias2)
        for i in range(int(c.layers)):
            h = self._encoder_layer(i, h)
        z = layer_norm(h, w["norm.weight"], w["norm.bias"])
        logits = linear(
            gelu(linear(z, w["cls_head.0.weight"], w["cls_head.0.bias"])),
            w["cls_head.2.weight"],
            w["cls_head.2.bias"],
        )
        reg = linear(
            gelu(linear(z, w["reg_head.0.weight"], w["reg_head.0.bias"])),
            w["reg_head.2.weight"],
            w["reg_head.2.bias"],
        )
        return {"logits": logits, "reg": reg, "assignment": A}


#: The settings this module implements (model.ModelConfig's and model.SegConfig's fields); a
#: checkpoint with any other goes to the torch modules.
MODEL_CONFIG_KEYS = frozenset(
    "text_dim point_dim seg_dim align_dim d_model heads enc_heads layers ff_mult dropout tau "
    "region_bias n_points knn use_cross_attn dual_stage use_assignment use_seg_prior use_text "
    "use_retrieval n_ret_keys ret_temp".split()
)
SEG_CONFIG_KEYS = frozenset("out_dim hidden knn n_points".split())


class _Seen(dict):
    """A weights dict that records which keys were read."""

    def __init__(self, *a) -> None:
        super().__init__(*a)
        self.read: set[str] = set()

    def __getitem__(self, k):
        self.read.add(k)
        return super().__getitem__(k)


def _unused_allowed(cfg) -> tuple[str, ...]:
    """Prefixes of modules torch builds whatever the settings, which these settings leave unused."""
    out: list[str] = []
    if not cfg.use_cross_attn:
        out += ["txt.", "ca_global.", "ca_part."]
    elif not cfg.dual_stage:
        out.append("ca_global.")
    if not (cfg.use_assignment and cfg.use_text):
        out.append("W.")
    if not cfg.use_retrieval:
        out += ["ret_keys", "ret_vals"]
    return tuple(out)


def supported(net: NumpyPredictor) -> str | None:
    """None when this module runs ``net``'s network as torch would; else why not (an unknown
    setting, a weight tensor the forward pass does not read, or a forward pass that fails)."""
    extra = set(vars(net.cfg)) - MODEL_CONFIG_KEYS
    if net.seg_cfg is not None:
        extra |= set(vars(net.seg_cfg)) - SEG_CONFIG_KEYS
    if extra:
        return f"settings this network does not implement: {sorted(extra)}"
    w, s = net.w, net.s
    sw, ss = _Seen(w), _Seen(s or {})
    try:
        net.w, net.s = sw, (ss if s is not None else None)
        rng = np.random.default_rng(0)
        x = rng.uniform(-1.0, 1.0, size=(16, 3)).astype(np.float32)
        dt = int(net.cfg.text_dim)
        T = rng.normal(size=(2, dt)).astype(np.float32)
        use_seg = s is not None and net.cfg.use_seg_prior
        if net.cfg.use_seg_prior and s is None:
            return "the checkpoint has no segmentation prior"
        seg = net.seg(x) if use_seg else None
        out = net.forward(x, seg, T, T[0], np.array([-1, 0, 1, -1] * 4))
        if not all(np.isfinite(v).all() for v in out.values()):
            return "the forward pass gives non-finite values"
    except (KeyError, ValueError, IndexError, AttributeError) as e:  # a missing or misshaped tensor
        return f"the forward pass fails: {type(e).__name__}: {e}"
    finally:
        net.w, net.s = w, s
    skip = _unused_allowed(net.cfg)
    unused = [k for k in set(w) - sw.read if not k.startswith(skip)]
    if s is not None and use_seg:
        unused += ["seg:" + k for k in set(s) - ss.read]
    if unused:
        return f"weights the numpy forward pass does not read: {sorted(unused)[:5]}"
    return None


# ---------------------------------------------------------------------------------- weights file
def _file_digest(path: Path) -> str:
    return hashlib.sha1(path.read_bytes()).hexdigest()[:16]


def arrays_path(checkpoint: Path) -> Path:
    """Where the numpy copy of ``checkpoint``'s weights is kept (predictor cache folder)."""
    from app.predictor.dataset import cache_dir

    return cache_dir() / f"net_{checkpoint.stem}_{_file_digest(checkpoint)}_v{ARRAYS_FORMAT}.npz"


def checkpoint_arrays(checkpoint: Path) -> dict[str, np.ndarray]:
    """The checkpoint's tensors and settings as numpy arrays (imports torch): ``meta`` (JSON),
    ``m.<name>`` (the predictor's state dict), ``s.<name>`` (the segmentation prior's)."""
    from app.predictor.train import load_checkpoint

    model, seg, norm, _ = load_checkpoint(checkpoint)
    meta = {
        "format": ARRAYS_FORMAT,
        "model_config": model.cfg.to_dict(),
        "seg_config": None if seg is None else dict(vars(seg.cfg)),
        "normalizer": {"mean": list(norm.mean), "std": list(norm.std)},
    }
    arrays: dict[str, np.ndarray] = {"meta": np.array(json.dumps(meta))}
    for k, v in model.state_dict().items():
        arrays["m." + k] = v.detach().cpu().float().numpy()
    if seg is not None:
        for k, v in seg.state_dict().items():
            arrays["s." + k] = v.detach().cpu().float().numpy()
    return arrays


def convert_checkpoint(checkpoint: Path, out: Path) -> None:
    """Write the checkpoint's tensors and settings as a torch-free .npz (atomically)."""
    arrays = checkpoint_arrays(checkpoint)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + f".{os.getpid()}.tmp.npz")
    np.savez(tmp, **arrays)  # type: ignore[arg-type]
    os.replace(tmp, out)


def _from_arrays(z) -> tuple[NumpyPredictor, NormArrays]:
    meta = json.loads(str(z["meta"]))
    keys = list(z.keys()) if isinstance(z, dict) else list(z.files)
    w = {k[2:]: z[k] for k in keys if k.startswith("m.")}
    s = {k[2:]: z[k] for k in keys if k.startswith("s.")} or None
    net = NumpyPredictor(meta["model_config"], w, meta["seg_config"], s)
    return net, NormArrays(**meta["normalizer"])


def load_arrays(path: Path) -> tuple[NumpyPredictor, NormArrays]:
    return _from_arrays(np.load(path, allow_pickle=False))


def load_numpy(checkpoint: Path) -> tuple[NumpyPredictor, NormArrays]:
    """The numpy network of ``checkpoint`` (converted once, then read from the cache), memoized;
    its ``unsupported`` says whether ``supported`` accepts it."""
    st = checkpoint.stat()
    key = (str(checkpoint.resolve()), st.st_mtime, st.st_size)
    with _LOCK:
        hit = _NETS.get(key)
    if hit is not None:
        return hit
    out = arrays_path(checkpoint)
    res = None
    if out.exists():
        try:
            res = load_arrays(out)
        except (OSError, ValueError, KeyError):
            res = None  # a damaged file is converted again
    if res is None:
        try:
            convert_checkpoint(checkpoint, out)
            res = load_arrays(out)
        except OSError:  # a cache folder that cannot be written: convert in memory
            res = _from_arrays(checkpoint_arrays(checkpoint))
    res[0].unsupported = supported(res[0])
    with _LOCK:
        _NETS.clear()
        _NETS[key] = res
    return res

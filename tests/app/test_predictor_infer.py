"""The predictor's fast paths: the numpy network (infer.py, the default) against the torch
modules, their shared kNN rule, the default scene's predictions pinned, the text embedding cache
(encoders.TextCache) and the torch forward's thread setting.

``tests/app/data/predictor_default_scene.npz`` holds the default scene's particles per object
(as ``physchoreo predict`` fills them) and what ``predict_object`` gave for them; after an
intended change of the predictions, write it again with
``python -m tests.app.test_predictor_infer`` and say in the change how far they moved."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from app.predictor import DEFAULT_CHECKPOINT

PIN = Path(__file__).parent / "data" / "predictor_default_scene.npz"
MODES = ("model", "blend")


@pytest.fixture(scope="module")
def nets():
    from app.predictor import infer
    from app.predictor.train import load_checkpoint

    model, seg, norm, _ = load_checkpoint(DEFAULT_CHECKPOINT)
    net, nnorm = infer.load_numpy(DEFAULT_CHECKPOINT)
    return model, seg, norm, net, nnorm


def _inputs(seed: int, n: int = 192, K: int = 3):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, 3)).astype(np.float32)
    x /= np.abs(x).max()
    T = rng.normal(size=(K, 384)).astype(np.float32)
    T /= np.linalg.norm(T, axis=1, keepdims=True)
    t0 = T.sum(0)
    t0 /= np.linalg.norm(t0)
    region = rng.integers(-1, K, size=n)
    return x, T, t0.astype(np.float32), region


@pytest.mark.parametrize("seed", [0, 1])
def test_numpy_network_matches_torch_modules(nets, seed):
    import torch

    model, seg, norm, net, nnorm = nets
    x, T, t0, region = _inputs(seed)
    with torch.no_grad():
        st = seg(torch.from_numpy(x)[None])[0].numpy()
        out = model(
            torch.from_numpy(x)[None],
            torch.from_numpy(st)[None],
            torch.from_numpy(T)[None],
            torch.ones(1, len(T), dtype=torch.bool),
            torch.from_numpy(t0)[None],
            torch.from_numpy(region)[None],
        )
    sn = net.seg(x)
    assert np.abs(sn - st).max() < 1e-5
    o = net.forward(x, st, T, t0, region)
    assert np.abs(o["logits"] - out["logits"][0].numpy()).max() < 1e-4
    assert np.abs(o["reg"] - out["reg"][0].numpy()).max() < 1e-4
    assert np.abs(o["assignment"] - out["assignment"][0].numpy()).max() < 1e-5
    assert nnorm.mean == list(norm.mean) and nnorm.std == list(norm.std)


def test_numpy_knn_is_the_nearest_set():
    from app.predictor import infer

    x = np.random.default_rng(3).normal(size=(64, 3)).astype(np.float32)
    idx = infer.knn_indices(x, 12)
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    ref = np.argsort(d, axis=1)[:, :12]
    assert all(set(a) == set(b) for a, b in zip(idx, ref, strict=True))


@pytest.mark.parametrize("n,P", [(192, 500), (192, 150), (50, 3000)])
def test_stratified_subset_keeps_every_part(n, P):
    from app.predictor import infer

    part = np.random.default_rng(P).integers(0, 4, size=P)
    a = infer.stratified_subset(part, n, np.random.default_rng(7))
    assert len(a) == min(n, P) and len(set(a.tolist())) == len(a)
    for k in range(4):  # at least 8 points of each part (all have more than 8 here)
        assert (part[a] == k).sum() >= min(8, (part == k).sum())


def test_predict_object_numpy_backend_agrees_off_lattice(nets, monkeypatch):
    """Random (tie-free) points: the two backends give the same prediction."""
    from app.predictor.api import predict_object

    rng = np.random.default_rng(5)
    x = rng.normal(size=(3000, 3)).astype(np.float32)
    pi = (x[:, 2] > 0).astype(np.int32)
    prompts = ["a stainless steel blade", "an oak handle"]
    monkeypatch.setenv("PHYSCHOREO_PREDICTOR_BACKEND", "torch")
    a = predict_object(x, pi, prompts, "a kitchen knife")
    monkeypatch.setenv("PHYSCHOREO_PREDICTOR_BACKEND", "numpy")
    b = predict_object(x, pi, prompts, "a kitchen knife")
    assert np.array_equal(a["material"], b["material"])
    for k in ("E", "rho"):
        assert np.allclose(a[k], b[k], rtol=1e-4)
    assert np.allclose(a["nu"], b["nu"], atol=1e-5)
    assert np.allclose(a["assignment"], b["assignment"], atol=1e-5)


def test_torch_forward_threads_restored_and_same_result(monkeypatch):
    import torch

    from app.predictor.api import predict_object

    rng = np.random.default_rng(6)
    x = rng.normal(size=(2000, 3)).astype(np.float32)
    pi = np.full(len(x), -1, np.int32)
    monkeypatch.setenv("PHYSCHOREO_PREDICTOR_BACKEND", "torch")
    before = torch.get_num_threads()
    monkeypatch.setenv("PHYSCHOREO_PREDICTOR_THREADS", "1")
    a = predict_object(x, pi, ["a soft gelatin jelly"], "a jelly cube")
    assert torch.get_num_threads() == before
    monkeypatch.setenv("PHYSCHOREO_PREDICTOR_THREADS", "2")
    b = predict_object(x, pi, ["a soft gelatin jelly"], "a jelly cube")
    assert np.array_equal(a["material"], b["material"])
    assert np.allclose(a["E"], b["E"], rtol=1e-4)


# ---------------------------------------------------------------------------------- text cache
class _FakeModel:
    """Deterministic 'embeddings' from the string, counting what it is asked to encode."""

    def __init__(self):
        self.seen: list[str] = []

    def encode(self, texts, **_kw):
        self.seen += list(texts)
        out = np.stack([np.random.default_rng(abs(hash(t)) % 2**32).normal(size=384) for t in texts])
        return (out / np.linalg.norm(out, axis=1, keepdims=True)).astype(np.float32)


def _encoder(tmp_path, fake):
    from app.predictor.encoders import MiniLMEncoder

    enc = MiniLMEncoder(cache=tmp_path)
    enc._model = fake
    return enc


def test_text_cache_round_trip_is_exact_and_skips_the_model(tmp_path):
    fake = _FakeModel()
    enc = _encoder(tmp_path, fake)
    texts = ["a soft gelatin jelly", "steel", "an oak handle", "steel"]
    e1 = enc.encode(texts)
    assert sorted(set(fake.seen)) == sorted(set(texts))
    enc.flush()
    fake2 = _FakeModel()
    enc2 = _encoder(tmp_path, fake2)
    e2 = enc2.encode(texts[::-1])
    assert fake2.seen == []  # every string came from the disk cache
    assert np.array_equal(e2, e1[::-1])  # bit for bit
    e3 = enc2.encode(["a new phrase", "steel"])
    assert fake2.seen == ["a new phrase"]
    assert np.array_equal(e3[1], e1[1])


def test_text_cache_merges_and_keeps_other_processes_strings(tmp_path, monkeypatch):
    from app.predictor.encoders import TextCache

    monkeypatch.setattr(TextCache, "MERGE_AT", 4)
    fa, fb = _FakeModel(), _FakeModel()
    a, b = _encoder(tmp_path, fa), _encoder(tmp_path, fb)
    ea = a.encode(["one", "two"])
    eb = b.encode(["three"])  # b opened the (empty) cache before a saved
    a.flush()
    b.flush()  # b's save keeps what a journaled
    c = _encoder(tmp_path, _FakeModel())
    got = c.encode(["one", "two", "three"])
    assert c._model.seen == []
    assert np.array_equal(got[:2], ea) and np.array_equal(got[2], eb[0])
    # past MERGE_AT journaled strings, they move into a sorted, memory-mapped store
    d = _encoder(tmp_path, _FakeModel())
    d.encode(["four", "five"])
    d.flush()
    folder = tmp_path / "text_all-minilm-l6-v2"
    gen = (folder / "CURRENT").read_text().strip()
    keys = np.load(folder / f"{gen}.keys.npy")
    assert len(keys) == 5 and np.all(np.diff(keys[:, 0].astype(np.float64)) >= 0)
    e = _encoder(tmp_path, _FakeModel())
    again = e.encode(["five", "one", "three"])
    assert e._model.seen == []
    assert np.array_equal(again[1], ea[0]) and np.array_equal(again[2], eb[0])


def test_text_cache_imports_the_single_file_cache(tmp_path):
    strings = np.array(["alpha", "beta gamma"])
    emb = np.random.default_rng(0).normal(size=(2, 384)).astype(np.float32)
    np.savez(tmp_path / "text_all-minilm-l6-v2.npz", strings=strings, emb=emb)
    enc = _encoder(tmp_path, _FakeModel())
    got = enc.encode(["beta gamma", "alpha"])
    assert enc._model.seen == []
    assert np.array_equal(got, emb[::-1])


def test_damaged_text_cache_is_encoded_again(tmp_path):
    folder = tmp_path / "text_all-minilm-l6-v2"
    folder.mkdir()
    (folder / "CURRENT").write_text("gmissing\n")
    (folder / "journal.npz").write_bytes(b"not a zip")
    fake = _FakeModel()
    enc = _encoder(tmp_path, fake)
    enc.encode(["x"])
    assert fake.seen == ["x"]
    enc.flush()
    assert _encoder(tmp_path, _FakeModel()).encode(["x"]).shape == (1, 384)


def test_weights_file_round_trip(nets, tmp_path):
    from app.predictor import infer

    _, _, norm, net, _ = nets
    out = tmp_path / "w.npz"
    infer.convert_checkpoint(DEFAULT_CHECKPOINT, out)
    net2, norm2 = infer.load_arrays(out)
    assert set(net2.w) == set(net.w) and (net2.s is None) == (net.s is None)
    x, T, t0, region = _inputs(4)
    a = net.forward(x, net.seg(x), T, t0, region)
    b = net2.forward(x, net2.seg(x), T, t0, region)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    mem, _ = infer._from_arrays(infer.checkpoint_arrays(DEFAULT_CHECKPOINT))
    assert np.array_equal(mem.forward(x, mem.seg(x), T, t0, region)["logits"], a["logits"])
    assert infer.arrays_path(DEFAULT_CHECKPOINT).name.startswith("net_predictor_")


# ---------------------------------------------------------------------------------- kNN rule
def _lattice(n_side: int = 7, shuffle: int = 0) -> np.ndarray:
    """Filled-lattice points (normalized as the predictor sees them): many exact distance ties."""
    from app.predictor.dataset import normalize_points

    g = np.stack(np.meshgrid(*[np.arange(n_side)] * 3, indexing="ij"), -1).reshape(-1, 3)
    x = (g * 0.0091 + np.array([0.24, 0.12, 0.16])).astype(np.float32)
    x = normalize_points(x)
    return x[np.random.default_rng(shuffle).permutation(len(x))[:192]]


def _rule(x: np.ndarray, k: int) -> np.ndarray:
    """The documented neighbour rule, written out: self, then by (float64 squared distance, index)."""
    x64 = x.astype(np.float64)
    out = []
    for i in range(len(x)):
        d2 = [
            ((x64[i, 0] - x64[j, 0]) ** 2 + (x64[i, 1] - x64[j, 1]) ** 2) + (x64[i, 2] - x64[j, 2]) ** 2
            for j in range(len(x))
        ]
        out.append([i] + sorted((j for j in range(len(x)) if j != i), key=lambda j: (d2[j], j))[: k - 1])
    return np.array(out)


@pytest.mark.parametrize("shuffle", [0, 1])
def test_knn_rule_is_the_same_in_torch_and_numpy_on_a_lattice(shuffle):
    import torch

    from app.predictor import infer, model

    x = _lattice(shuffle=shuffle)
    d = np.linalg.norm(x[:, None].astype(np.float64) - x[None], axis=-1)
    kth = np.sort(d, 1)[:, 11:13]
    assert (np.abs(kth[:, 0] - kth[:, 1]) < 1e-9).mean() > 0.1  # the k-th neighbour ties often
    a = infer.knn_indices(x, 12)
    b = model.knn_indices(torch.from_numpy(x)[None], 12)[0].numpy()
    assert np.array_equal(a, b)
    assert np.array_equal(a, _rule(x, 12))
    # batched (training) and one object at a time give the same rows
    xb = torch.from_numpy(np.stack([x, _lattice(shuffle=shuffle + 5)]))
    assert np.array_equal(model.knn_indices(xb, 12)[0].numpy(), a)


def test_knn_self_first_with_duplicate_points():
    import torch

    from app.predictor import infer, model

    x = np.random.default_rng(2).normal(size=(40, 3)).astype(np.float32)
    x[30] = x[3]  # a duplicate of an earlier point
    a = infer.knn_indices(x, 5)
    assert np.array_equal(a[:, 0], np.arange(40)) and a[30, 1] == 3 and a[3, 1] == 30
    assert np.array_equal(a, model.knn_indices(torch.from_numpy(x)[None], 5)[0].numpy())


# ---------------------------------------------------------------------------------- default scene
def _scene_objects() -> list[dict]:
    """The default scene's objects as predict_object inputs (the fill of ``physchoreo predict``)."""
    from app.pipeline import prepare
    from engine.assemble import part_prompts

    prep = prepare(Path(__file__).resolve().parents[2] / "assets" / "scenes" / "default.yaml")
    ps, scene = prep.particles, prep.scene
    prompts = part_prompts(scene, ps)
    objs = []
    for oi, name in enumerate(ps.object_names):
        sel = np.flatnonzero(ps.object == oi)
        parts = [k for k, pn in enumerate(ps.part_names) if pn.startswith(name + "/")]
        local = {k: j for j, k in enumerate(parts)}
        obj = scene.object(name)
        objs.append(
            {
                "name": name,
                "x": ps.x[sel].astype(np.float32),
                "pi": np.array([local[int(p)] for p in ps.part[sel]], np.int32),
                "prompts": list(prompts[name]),
                "global": obj.prompt if obj is not None else None,
            }
        )
    return objs


def _predict_all(objs: list[dict], mode: str) -> list[dict]:
    from app.predictor.api import predict_object

    return [predict_object(o["x"], o["pi"], o["prompts"], o["global"], mode=mode) for o in objs]


def write_pin(path: Path = PIN) -> None:
    """Store the default scene's objects and the current predictions (both modes)."""
    import os

    os.environ.pop("PHYSCHOREO_PREDICTOR_BACKEND", None)
    objs = _scene_objects()
    arrays: dict[str, np.ndarray] = {}
    meta = []
    for i, o in enumerate(objs):
        arrays[f"x{i}"], arrays[f"pi{i}"] = o["x"], o["pi"]
        meta.append({"name": o["name"], "prompts": o["prompts"], "global": o["global"]})
    for mode in MODES:
        for i, r in enumerate(_predict_all(objs, mode)):
            for k in ("material", "E", "nu", "rho"):
                arrays[f"{mode}.{k}{i}"] = r[k]
    arrays["meta"] = np.array(json.dumps(meta))
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays)  # type: ignore[arg-type]


def _pinned() -> tuple[list[dict], dict]:
    z = np.load(PIN, allow_pickle=False)
    meta = json.loads(str(z["meta"]))
    objs = [dict(m, x=z[f"x{i}"], pi=z[f"pi{i}"]) for i, m in enumerate(meta)]
    return objs, {k: z[k] for k in z.files if "." in k}


def _close(a: dict, b: dict, rtol: float, atol_nu: float) -> None:
    assert np.array_equal(a["material"], b["material"])
    for k in ("E", "rho"):
        np.testing.assert_allclose(a[k], b[k], rtol=rtol)
    np.testing.assert_allclose(a["nu"], b["nu"], rtol=0, atol=atol_nu)


@pytest.mark.parametrize("mode", MODES)
def test_default_scene_both_backends_pick_the_same_neighbours(mode, monkeypatch):
    """On the default scene's lattice particles (many kNN ties) torch and numpy agree to 2e-5."""
    objs, _ = _pinned()
    monkeypatch.setenv("PHYSCHOREO_PREDICTOR_BACKEND", "torch")
    a = _predict_all(objs, mode)
    monkeypatch.setenv("PHYSCHOREO_PREDICTOR_BACKEND", "numpy")
    b = _predict_all(objs, mode)
    for ra, rb in zip(a, b, strict=True):
        _close(ra, rb, rtol=2e-5, atol_nu=2e-6)


@pytest.mark.parametrize("mode", MODES)
def test_default_scene_predictions_are_pinned(mode, monkeypatch):
    """The default (numpy) backend reproduces the stored predictions: materials equal, E and rho
    within 1e-4 relative, nu within 1e-5 (BLAS rounding across machines). ``model``: the network
    alone; ``blend``: with the text lookup and grounding, as ``physchoreo predict`` runs it."""
    monkeypatch.delenv("PHYSCHOREO_PREDICTOR_BACKEND", raising=False)
    objs, ref = _pinned()
    for i, r in enumerate(_predict_all(objs, mode)):
        _close(r, {k: ref[f"{mode}.{k}{i}"] for k in ("material", "E", "nu", "rho")}, 1e-4, 1e-5)


def test_default_backend_never_imports_torch(tmp_path):
    """A fresh process predicts a lattice object on the default backend without importing torch."""
    code = (
        "import sys, numpy as np\n"
        "from app.predictor.api import predict_object\n"
        "g = np.stack(np.meshgrid(*[np.arange(12)] * 3, indexing='ij'), -1).reshape(-1, 3) * 0.01\n"
        "r = predict_object(g.astype(np.float32), (g[:, 2] > 0.05).astype(np.int32),\n"
        "    ['a soft rubber body', 'a hard plastic beak'], 'a yellow rubber duck')\n"
        "print(len(r['E']), 'torch' in sys.modules)\n"
    )
    import os

    env = {k: v for k, v in os.environ.items() if k != "PHYSCHOREO_PREDICTOR_BACKEND"}
    env.update(TI_SKIP_VERSION_CHECK="ON", HF_HUB_OFFLINE="1")
    root = Path(__file__).resolve().parents[2]
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
        cwd=root,
        check=False,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split()[-2:] == ["1728", "False"]


def test_unsupported_network_goes_to_torch(nets, monkeypatch):
    from app.predictor import api, infer

    _, _, _, net, nnorm = nets
    assert infer.supported(net) is None
    odd = infer.NumpyPredictor(dict(vars(net.cfg), new_switch=True), net.w, vars(net.seg_cfg), net.s)
    assert "new_switch" in (infer.supported(odd) or "")
    extra = infer.NumpyPredictor(
        vars(net.cfg), dict(net.w, **{"gate.weight": np.ones(3, np.float32)}), vars(net.seg_cfg), net.s
    )
    assert "gate.weight" in (infer.supported(extra) or "")
    missing = infer.NumpyPredictor(
        vars(net.cfg), {k: v for k, v in net.w.items() if k != "psi.weight"}, vars(net.seg_cfg), net.s
    )
    assert "psi.weight" in (infer.supported(missing) or "")
    # predict_object runs the torch modules for such a network (same result as asking for torch)
    odd.unsupported = infer.supported(odd)
    monkeypatch.delenv("PHYSCHOREO_PREDICTOR_BACKEND", raising=False)
    monkeypatch.setattr(infer, "load_numpy", lambda _p: (odd, nnorm))
    x = _lattice()
    with pytest.warns(RuntimeWarning, match="running the torch modules"):
        a = api.predict_object(
            x, np.zeros(len(x), np.int32), ["a soft gelatin jelly"], "a jelly", mode="model"
        )
    monkeypatch.setenv("PHYSCHOREO_PREDICTOR_BACKEND", "torch")
    b = api.predict_object(x, np.zeros(len(x), np.int32), ["a soft gelatin jelly"], "a jelly", mode="model")
    assert np.array_equal(a["E"], b["E"])


if __name__ == "__main__":
    write_pin()
    print(f"wrote {PIN}")

"""The predictor's fast paths: the numpy network (infer.py) against the torch modules, the text
embedding cache (encoders.TextCache) and the torch forward's thread setting."""

from __future__ import annotations

import numpy as np
import pytest

from app.predictor import DEFAULT_CHECKPOINT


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
def test_stratified_subset_is_the_training_draw(n, P):
    from app.predictor import infer
    from app.predictor.train import stratified_subset

    part = np.random.default_rng(P).integers(0, 4, size=P)
    a = infer.stratified_subset(part, n, np.random.default_rng(7))
    b = stratified_subset(part, n, np.random.default_rng(7))
    assert np.array_equal(a, b)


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

"""`physchoreo generate` offline: a tiny random-weight WanVACEPipeline is built here from configs,
saved as a model folder and run through the real CLI on CPU on a rollout folder (trajectory.npz,
report.json and a scene file with a camera) with this project's own rendered control videos.
Checks the outputs (frames, size, fps), that the control video reaches the model, the settings
JSON, and every bad-input path (exit 2, no traceback)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("diffusers")

from app.cli import main  # noqa: E402
from app.export import probe_video, read_video  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
WORDS = "a the red jelly cube falls on ground and bounces".split()
FAST = ["--frames", "9", "--size", "32x32", "--steps", "2", "--guidance", "1", "--device", "cpu", "--quiet"]


def build_tiny_pipeline(folder: Path) -> Path:
    """Random-weight WanVACEPipeline small enough for a CPU test, saved with save_pretrained."""
    import torch
    from diffusers import (
        AutoencoderKLWan,
        FlowMatchEulerDiscreteScheduler,
        WanVACEPipeline,
        WanVACETransformer3DModel,
    )
    from tokenizers import Tokenizer, models, pre_tokenizers
    from transformers import PreTrainedTokenizerFast, UMT5Config, UMT5EncoderModel

    torch.manual_seed(0)
    vae = AutoencoderKLWan(
        base_dim=3, z_dim=16, dim_mult=[1, 1, 1, 1], num_res_blocks=1, temperal_downsample=[False, True, True]
    )
    transformer = WanVACETransformer3DModel(
        patch_size=(1, 2, 2),
        num_attention_heads=2,
        attention_head_dim=12,
        in_channels=16,
        out_channels=16,
        text_dim=32,
        freq_dim=256,
        ffn_dim=32,
        num_layers=3,
        cross_attn_norm=True,
        qk_norm="rms_norm_across_heads",
        rope_max_seq_len=32,
        vace_layers=[0, 2],
        vace_in_channels=96,
    )
    encoder = UMT5EncoderModel(
        UMT5Config(
            vocab_size=64,
            d_model=32,
            d_kv=8,
            d_ff=64,
            num_layers=2,
            num_heads=4,
            relative_attention_num_buckets=8,
        )
    )
    vocab = {w: i for i, w in enumerate(["<pad>", "</s>", "<unk>", *WORDS])}
    tok = Tokenizer(models.WordLevel(vocab, unk_token="<unk>"))
    tok.pre_tokenizer = pre_tokenizers.Whitespace()
    tokenizer = PreTrainedTokenizerFast(
        tokenizer_object=tok, pad_token="<pad>", eos_token="</s>", unk_token="<unk>"
    )
    pipe = WanVACEPipeline(
        tokenizer=tokenizer,
        text_encoder=encoder,
        vae=vae,
        scheduler=FlowMatchEulerDiscreteScheduler(shift=3.0),
        transformer=transformer,
    )
    pipe.save_pretrained(folder)
    return folder


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory) -> Path:
    return build_tiny_pipeline(tmp_path_factory.mktemp("tiny_wan_vace"))


def write_rollout(folder: Path, frames: int = 13, fps: float = 24.0) -> Path:
    """A rollout in trajectory.npz form: a 10^3-particle cube (1 cm spacing) drops onto the ground
    and squashes, seen by the scene file's camera. (Written here rather than simulated, so these
    tests exercise `generate` alone.)"""
    from app.io import write_json_atomic, write_npz_atomic

    g = (np.arange(10) - 4.5) * 0.01
    x0 = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3).astype(np.float32)
    surface = np.any(np.abs(x0) > 0.04, axis=1)
    t = np.arange(frames) / fps
    pos = []
    for tt in t:
        drop = min(0.5 * 9.81 * tt**2, 0.1)  # falls 10 cm, then rests squashed
        squash = 1.0 - 0.3 * min(max(0.5 * 9.81 * tt**2 - 0.08, 0.0) / 0.02, 1.0)
        x = x0.copy()
        x[:, 2] = (x0[:, 2] + 0.045) * squash + 0.15 - drop
        x[:, :2] *= 1.0 + 0.5 * (1.0 - squash)
        pos.append(x)
    scene = folder / "scene.yaml"
    scene.write_text(
        "objects:\n  - name: cube\n    prompt: a red jelly cube\n"
        "camera:\n  position: [0.35, -0.35, 0.25]\n  look_at: [0, 0, 0.06]\n  fov: 40\n"
    )
    n = len(x0)
    write_npz_atomic(
        folder / "trajectory.npz",
        positions=np.stack(pos).astype(np.float32),
        times=t,
        object=np.zeros(n, np.int32),
        object_names=["cube"],
        part=np.zeros(n, np.int32),
        part_names=["cube/body"],
        surface=surface,
        material=np.zeros((frames, n), np.int8),
        E=np.full((frames, n), 2e4, np.float32),
        nu=np.full((frames, n), 0.3, np.float32),
        rho=np.full((frames, n), 1000.0, np.float32),
    )
    write_json_atomic(folder / "report.json", {"scene": str(scene), "spacing": 0.01})
    return folder


@pytest.fixture(scope="module")
def rollout(tmp_path_factory) -> Path:
    return write_rollout(tmp_path_factory.mktemp("rollout"))


class Spy:
    """Records what reaches the model: the video tensor the pipeline encodes (prepare_video_latents)
    and the control latents the transformer's VACE branch gets (its forward), per run tag."""

    def __init__(self, mp: pytest.MonkeyPatch) -> None:
        from diffusers import WanVACEPipeline, WanVACETransformer3DModel

        self.tag = "?"
        self.videos: dict[str, object] = {}
        self.control: dict[str, list] = {}
        forward = WanVACETransformer3DModel.forward
        prepare = WanVACEPipeline.prepare_video_latents

        def spy_forward(model, *args, **kwargs):
            self.control.setdefault(self.tag, []).append(kwargs["control_hidden_states"].detach().clone())
            return forward(model, *args, **kwargs)

        def spy_prepare(pipe, video, *args, **kwargs):
            self.videos[self.tag] = video.detach().clone()
            return prepare(pipe, video, *args, **kwargs)

        mp.setattr(WanVACETransformer3DModel, "forward", spy_forward)
        mp.setattr(WanVACEPipeline, "prepare_video_latents", spy_prepare)


@pytest.fixture(scope="module")
def spy():
    with pytest.MonkeyPatch.context() as mp:
        yield Spy(mp)


@pytest.fixture(scope="module")
def first_run(tiny_model, rollout, tmp_path_factory, spy):
    out = tmp_path_factory.mktemp("gen") / "depth.mp4"
    spy.tag = "depth"
    rc = main(gen_argv(rollout, tiny_model, "--out", str(out), "--seed", "3"))
    return rc, out


def gen_argv(rollout: Path, model: Path, *extra: str) -> list[str]:
    return [
        "generate",
        str(rollout),
        "--model",
        str(model),
        "--prompt",
        "a red jelly cube falls",
        *extra,
        *FAST,
    ]


def _frames(path: Path) -> np.ndarray:
    return np.stack(list(read_video(path))).astype(np.float32)


def test_generate_writes_video_preview_and_settings(first_run, tiny_model, rollout, capsys):
    rc, out = first_run
    assert rc == 0
    meta = probe_video(out)
    assert (meta["frames"], meta["width"], meta["height"], meta["fps"]) == (9, 32, 32, 16.0)
    assert meta["codec"].startswith("h264")
    prev = probe_video(out.with_name("depth_preview.mp4"))
    assert (prev["frames"], prev["width"], prev["height"]) == (9, 64, 32)  # control | generated
    ctrl = out.with_name("depth_control.mp4")
    assert probe_video(ctrl)["frames"] == 9
    # the preview's left half is the control video, its right half the generated one
    p, c, g = _frames(out.with_name("depth_preview.mp4")), _frames(ctrl), _frames(out)
    assert np.abs(p[:, :, :32] - c).mean() < 6 and np.abs(p[:, :, 32:] - g).mean() < 6
    assert c.max() > 100  # the depth control shows the cube
    rec = json.loads(out.with_name("depth.json").read_text())
    assert rec["model"]["given"] == str(tiny_model) and rec["model"]["pipeline"] == "WanVACEPipeline"
    assert rec["model"]["spatial_factor"] == 16 and rec["model"]["temporal_factor"] == 4
    assert rec["rollout"] == str(rollout) and rec["prompt"] == "a red jelly cube falls"
    assert (rec["control"], rec["frames"], rec["size"], rec["fps"]) == ("depth", 9, [32, 32], 16.0)
    assert (rec["steps"], rec["seed"], rec["guidance_scale"]) == (2, 3, 1.0)
    assert (rec["device"], rec["device_used"], rec["dtype"]) == ("cpu", "cpu", "float32")
    assert "scene camera" in rec["control_video"]["camera"]["source"]
    assert rec["versions"]["diffusers"] and rec["timings_s"]["denoise"] > 0
    assert rec["outputs"]["video"]["frames"] == 9


def test_control_video_reaches_the_model(first_run, tiny_model, rollout, tmp_path, spy):
    """The control frames reach the model: the pipeline encodes exactly our control video, and
    another control kind gives the transformer's VACE branch other control latents. (Random tiny
    weights barely change the decoded pixels, so the checks are on the model's inputs.)"""
    rc, out = first_run
    assert rc == 0
    spy.tag = "tracking"
    argv = gen_argv(
        rollout, tiny_model, "--seed", "3", "--out", str(tmp_path / "tracking.mp4"), "--control", "tracking"
    )
    assert main(argv) == 0
    assert all(len(spy.control[k]) == 2 for k in ("depth", "tracking"))  # 2 steps, no guidance
    d, trk = spy.control["depth"][0], spy.control["tracking"][0]
    assert d.shape == trk.shape and d.shape[1] == 96  # 16 inactive + 16 reactive + 64 mask channels
    assert torch_equal(d, spy.control["depth"][1])  # the same control at every step
    assert float((d - trk).abs().max()) > 0  # another control video, other control latents
    # the pipeline encodes exactly our control frames (in [-1, 1], (1, 3, F, H, W))
    ctrl = _frames(out.with_name("depth_control.mp4"))
    v = spy.videos["depth"][0].permute(1, 2, 3, 0).numpy()
    np.testing.assert_allclose(v, ctrl / 127.5 - 1.0, atol=1e-5)
    vt = spy.videos["tracking"][0].permute(1, 2, 3, 0).numpy()
    np.testing.assert_allclose(vt, _frames(tmp_path / "tracking_control.mp4") / 127.5 - 1.0, atol=1e-5)
    assert np.abs(vt - v).max() > 0.5  # the tracking control is another video
    assert json.loads((tmp_path / "tracking.json").read_text())["control"] == "tracking"


def torch_equal(a, b) -> bool:
    import torch

    return bool(torch.equal(a, b))


def test_reference_image_and_trajectory_control(tiny_model, rollout, tmp_path):
    out = tmp_path / "t.mp4"
    extra = ["--control", "trajectory", "--reference", "auto", "--reference-mode", "first-frame"]
    rc = main(gen_argv(rollout, tiny_model, *extra, "--out", str(out)))
    assert rc == 0
    assert probe_video(out)["frames"] == 9
    rec = json.loads((tmp_path / "t.json").read_text())
    assert (rec["control"], rec["reference"], rec["reference_mode"]) == ("trajectory", "auto", "first-frame")
    blobs = _frames(tmp_path / "t_control.mp4")
    assert blobs.max() > 150 and (blobs.mean(axis=-1) < 20).mean() > 0.5  # white blobs on black


def _run(capsys, *argv) -> tuple[int, str]:
    rc = main(["generate", *argv])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return rc, err


@pytest.mark.parametrize(
    ("argv", "expect"),
    [
        (["--frames", "8"], ["--frames", "4k+1", "nearest: 5 or 9"]),
        (["--frames", "83"], ["--frames", "nearest: 81 or 85"]),
        (["--size", "30x40"], ["--size", "multiples of 16", "32x48"]),
        (["--steps", "0"], ["--steps"]),
        (["--prompt", " "], ["--prompt"]),
    ],
)
def test_bad_settings_exit_2(capsys, tiny_model, rollout, argv, expect):
    args = ["--prompt", "a cube", *FAST, *argv]
    rc, err = _run(capsys, str(rollout), "--model", str(tiny_model), *args)
    assert rc == 2
    for e in expect:
        assert e in err


def test_missing_model_folder_exit_2(capsys, rollout, tmp_path):
    rc, err = _run(capsys, str(rollout), "--model", str(tmp_path / "no" / "such"), "--prompt", "x", *FAST)
    assert rc == 2 and "not found" in err and str(tmp_path / "no" / "such") in err


def test_uncached_hub_id_exit_2(capsys, rollout, tmp_path, monkeypatch):
    monkeypatch.setenv("HF_HUB_CACHE", str(tmp_path / "empty_cache"))
    rc, err = _run(
        capsys, str(rollout), "--model", "Wan-AI/Wan2.1-VACE-1.3B-diffusers", "--prompt", "x", *FAST
    )
    assert rc == 2
    assert "not in the Hugging Face cache" in err and "hf download Wan-AI/Wan2.1-VACE-1.3B-diffusers" in err
    assert str(tmp_path / "empty_cache") in err


def test_folder_that_is_not_a_vace_checkpoint_exit_2(capsys, rollout, tmp_path):
    (tmp_path / "m").mkdir()
    rc, err = _run(capsys, str(rollout), "--model", str(tmp_path / "m"), "--prompt", "x", *FAST)
    assert rc == 2 and "model_index.json" in err
    (tmp_path / "m" / "model_index.json").write_text('{"_class_name": "WanPipeline"}')
    rc, err = _run(capsys, str(rollout), "--model", str(tmp_path / "m"), "--prompt", "x", *FAST)
    assert rc == 2 and "WanPipeline" in err and "WanVACEPipeline" in err


def test_missing_rollout_and_reference_exit_2(capsys, tiny_model, rollout, tmp_path):
    rc, err = _run(capsys, str(tmp_path / "nope"), "--model", str(tiny_model), "--prompt", "x", *FAST)
    assert rc == 2 and "trajectory.npz" in err
    missing = str(tmp_path / "none.png")
    rc, err = _run(
        capsys, str(rollout), "--model", str(tiny_model), "--prompt", "x", "--reference", missing, *FAST
    )
    assert rc == 2 and "--reference" in err and "not found" in err


def test_no_gpu_exit_2(capsys, tiny_model, rollout, tmp_path):
    import torch

    if torch.cuda.is_available():
        pytest.skip("a CUDA GPU is present")
    argv = [a for a in FAST if a not in ("--device", "cpu")]
    rc, err = _run(
        capsys, str(rollout), "--model", str(tiny_model), "--prompt", "x", "--device", "cuda", *argv
    )
    assert rc == 2 and "no CUDA GPU" in err
    # a large model (transformer weights over 1 GiB; a sparse file here) under --device auto
    big = tmp_path / "big"
    (big / "transformer").mkdir(parents=True)
    (big / "vae").mkdir()
    for sub in ("transformer", "vae"):
        (big / sub / "config.json").write_text((tiny_model / sub / "config.json").read_text())
    (big / "model_index.json").write_text((tiny_model / "model_index.json").read_text())
    with open(big / "transformer" / "diffusion_pytorch_model.safetensors", "wb") as f:
        f.truncate(3 << 30)
    rc, err = _run(capsys, str(rollout), "--model", str(big), "--prompt", "x", "--device", "auto", *argv)
    assert rc == 2 and "large model" in err and "GPU" in err


def test_no_heavy_imports_until_the_command_runs():
    code = (
        "import sys; import app.generate, app.cli; p = app.cli.build_parser(); "
        "print('torch' in sys.modules, 'diffusers' in sys.modules)"
    )
    r = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120, check=False
    )
    assert r.stdout.split() == ["False", "False"], r.stderr[-1000:]

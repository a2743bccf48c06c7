"""Scrub benchmark: how long the browser takes to show another frame of a rollout.

    python -m app.viewer.bench_scrub [--particles 30000] [--frames 121] [--switches 60] [--out F.json]

It opens the real viewer (``ViewerApp``) on a generated one-object scene filled to about
``--particles`` particles, gives it a synthetic rollout of ``--frames`` frames (the rest state
with a wobble, so every frame differs; no physics is run), uploads the frames as the app does
(one point cloud per frame) and drives headless Chromium: the Frame slider's number box is focused
and the up-arrow key pressed, one frame at a time. For each press it measures, in the page, the time
from the keydown event to the first animation frame after the new frame's node became visible
(the slider update goes to the server, which flips two visibility flags and sends them back;
so this is the full round trip plus a render). Prints a summary and writes it as JSON.
Chromium runs with --disable-gpu here (software WebGL), a pessimistic setting for the render.
"""

from __future__ import annotations

import argparse
import re
import shutil
import socket
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

CHROMIUM = "/usr/bin/chromium"
#: how Chromium draws WebGL here (no GPU): the default, and the alternatives tried (--gl NAME)
GL_MODES = {
    "disable-gpu": ["--disable-gpu"],  # WebGL falls back to SwiftShader in the browser process
    "angle-swiftshader": ["--use-angle=swiftshader", "--enable-unsafe-swiftshader"],
    "angle-gl-egl": ["--use-gl=angle", "--use-angle=gl-egl"],  # Mesa (llvmpipe) through ANGLE
    "egl": ["--use-gl=egl"],  # Mesa's EGL directly
}
ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
SCENE = """\
objects:
  - name: cube
    mesh: cube.glb
    prompt: a rubber cube
    parts:
      body: {{prompt: a rubber cube, material: elastic, E: 1.0e5, nu: 0.3, rho: 1000}}
    position: [0.0, 0.0, 0.15]
sim:
  duration: {duration}
  fps: 24
  grid: {grid}
  domain: [[-0.3, -0.3, 0.0], [0.3, 0.3, 0.6]]
"""

#: before the page loads: note when the page's main thread receives a message batch that flips
#: scene-node visibility (viser decodes messages in a worker and posts them to the page)
JS_INIT = """(() => {
  const W = window.Worker; window.__visMsgs = [];
  window.Worker = function (...a) {
    const w = new W(...a);
    w.addEventListener('message', (e) => {
      const d = e.data;
      if (d && d.messages && d.messages.some((m) => m.type === 'SetSceneNodeVisibilityMessage'))
        window.__visMsgs.push(performance.now());
    });
    return w;
  };
  window.Worker.prototype = W.prototype;
})();"""

#: once, after the frames are uploaded: hooks that time each armed switch in the page itself
#: (keydown, start and end of the render that first draws the new frame, the animation frame after
#: it: the frame is on screen then, as Chromium starts a frame once the previous one is presented)
JS_LISTEN = """() => {
  if (window.__arm !== undefined) return;
  const m = window.__viserMutable, sc = m.scene;
  const info = () => window.__viserTestpoints.rendererInfo.render.frame;
  const vis = (n) => { const o = m.nodeRefFromName[n]; return !!(o && o.visible); };
  window.__arm = null;
  document.addEventListener('keydown', () => {
    const a = window.__arm;
    if (a && a.t0 === null) { a.t0 = performance.now(); a.kf = info(); }
  }, true);
  let start = null;
  const pb = sc.onBeforeRender, pa = sc.onAfterRender;
  sc.onBeforeRender = (...x) => { if (pb) pb(...x); start = performance.now(); };
  sc.onAfterRender = (...x) => {
    if (pa) pa(...x);
    const a = window.__arm;
    if (!a || a.t0 === null) return;
    if (a.end === null && a.names.some(vis)) {
      a.start = start; a.end = performance.now(); a.renders = info() - a.kf;
      requestAnimationFrame(() => { a.shown = performance.now(); });
    }
    if (a.full && a.fullEnd === null && vis(a.full)) {
      a.fullEnd = performance.now();
      requestAnimationFrame(() => { a.fullShown = performance.now(); });
    }
  };
}"""

JS_ARM = """({names, full}) => { window.__arm = {names, full, t0: null, kf: 0, start: null, end: null,
  shown: null, renders: null, fullEnd: null, fullShown: null}; }"""

JS_RESULT = """async ({timeout}) => {
  const a = window.__arm, until = performance.now() + timeout;
  while (performance.now() < until && (a.shown === null || (a.full && a.fullShown === null)))
    await new Promise((r) => setTimeout(r, 10));
  const msg = a.t0 === null ? null : window.__visMsgs.find((t) => t >= a.t0);
  return {...a, msg: msg === undefined ? null : msg, origin: performance.timeOrigin};
}"""

JS_RENDER_MS = """async () => {
  // viser renders on demand; requestRender() opens a 250 ms window of back-to-back renders:
  // the renders done in it give the time of one render of the scene
  const info = window.__viserTestpoints.rendererInfo;
  const m = window.__viserMutable;
  await new Promise(r => setTimeout(r, 1200));
  const f0 = info.render.frame, t0 = performance.now();
  m.requestRender();
  await new Promise(r => setTimeout(r, 300));
  const n = info.render.frame - f0, dt = performance.now() - t0;
  return n > 0 ? dt / n : null;
}"""

JS_RENDERER = """() => { const c = document.createElement('canvas');
  const g = c.getContext('webgl2') || c.getContext('webgl'); if (!g) return 'no WebGL';
  const e = g.getExtension('WEBGL_debug_renderer_info');
  return e ? g.getParameter(e.UNMASKED_RENDERER_WEBGL) : g.getParameter(g.RENDERER); }"""

JS_FRAMES = """() => window.__viserTestpoints.rendererInfo.render.frame"""

JS_HAS = """(name) => { const m = window.__viserMutable;
  return !!(m && m.nodeRefFromName && m.nodeRefFromName[name]); }"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _scene(folder: Path, particles: int, frames: int) -> Path:
    """A cube scene with grid chosen so the fill gives about `particles` particles."""
    import trimesh

    trimesh.creation.box(extents=(0.2, 0.2, 0.2)).export(folder / "cube.glb")
    # particles ~ (0.2 / h)^3 inside plus the surface samples, h = dx / 2 = 0.6 / grid / 2 (fitted once)
    h = 0.2 / (0.96 * particles) ** (1 / 3)
    grid = max(8, int(round(0.6 / (2 * h))))
    p = folder / "bench.yaml"
    p.write_text(SCENE.format(duration=(frames - 1) / 24.0, grid=grid))
    return p


def synthetic_rollout(x0: np.ndarray, fields, frames: int, fps: float = 24.0) -> SimpleNamespace:
    """Positions x0 + a travelling wobble (a few mm), fields constant: shaped like RolloutResult."""
    t = np.arange(frames) / fps
    phase = x0[:, 0] * 40.0
    pos = np.empty((frames, len(x0), 3), np.float32)
    for i, ti in enumerate(t):
        pos[i] = x0
        pos[i, :, 2] += 0.004 * np.sin(2 * np.pi * 2 * ti + phase)
    rep = lambda a: np.broadcast_to(a, (frames, len(a))).copy()
    return SimpleNamespace(
        times=t,
        positions=pos,
        material=rep(fields.material),
        E=rep(fields.E),
        nu=rep(fields.nu),
        rho=rep(fields.rho),
        stats={},
        diverged=None,
    )


def run(
    particles: int = 30_000,
    frames: int = 121,
    switches: int = 60,
    timeout_ms: float = 10_000,
    viewport: tuple[int, int] = (1280, 800),
    views: tuple[str, ...] = ("default", "zoomed", "surface"),
    gl: str = "disable-gpu",
    point_shape: str | None = None,
    point_shading: str | None = None,
    preview: bool = True,
    flush: bool = True,
) -> dict:
    from playwright.sync_api import sync_playwright

    import app.viewer.app as viewer_app
    from app.viewer.app import make_app

    if point_shape:  # an experiment: draw the points another way than the app does
        viewer_app.POINT_SHAPE = point_shape
    if point_shading:
        viewer_app.POINT_SHADING = point_shading
    if not preview:  # for comparison: always switch the full clouds (no surface preview)
        viewer_app.SCRUB_LOD_MAX_SHARE = 0.0
    viewer_app.SCRUB_FLUSH = flush  # False, for comparison: switches wait for viser's message window
    from app.viewer.studio import Studio

    tmp = Path(tempfile.mkdtemp(prefix="physchoreo-bench-"))
    app = None
    try:
        scene = _scene(tmp, particles, frames)
        t0 = time.perf_counter()
        studio = Studio(scene)
        prep_s = time.perf_counter() - t0
        port = _free_port()
        app = make_app(studio, port=port)
        studio.result = synthetic_rollout(studio.particles.x, studio.fields, frames)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS + GL_MODES[gl])
            page = browser.new_page(viewport={"width": viewport[0], "height": viewport[1]})
            page.add_init_script(JS_INIT)
            page.goto(f"http://127.0.0.1:{port}")
            page.wait_for_function("() => !document.body.innerText.includes('Connecting')", timeout=60_000)
            page.wait_for_function(JS_HAS, arg="/particles", timeout=60_000)
            page.add_style_tag(content="[class*='Notification'] { display: none !important; }")
            renderer = page.evaluate(JS_RENDERER)
            t0 = time.perf_counter()
            app._upload_frames()
            last = f"/frames/f{frames - 1:04d}"
            page.wait_for_function(JS_HAS, arg=last, timeout=300_000, polling=100)
            upload_s = time.perf_counter() - t0
            # the Frame slider's number box (Timeline panel): a form field, so viser's keyboard
            # camera controls and the app's hotkeys leave the key alone; ArrowUp steps by one
            box = (
                page.locator("label")
                .filter(has_text=re.compile("^Frame$"))
                .first.locator("xpath=ancestor::div[contains(@class, 'Flex-root')][1]")
                .locator("input:not([type='hidden'])")
                .last
            )
            client = next(iter(app.server.get_clients().values()))
            # when the server's slider callback starts showing a frame (wall clock, as the page's
            # performance.timeOrigin + now(); one machine, one clock)
            server_at: list[float] = []
            show_frame = app.show_frame

            def timed_show_frame(i: int) -> None:
                server_at.append(time.time() * 1000.0)
                show_frame(i)

            # the slider callback looks the method up per call
            app.show_frame = timed_show_frame  # type: ignore[method-assign]
            results = {}
            c = client.camera
            home = (np.asarray(c.position).copy(), np.asarray(c.look_at).copy())
            all_views = {
                "default": ("default view", 1.0, False),
                "zoomed": ("zoomed out x4", 4.0, False),
                "surface": ("default view, surface particles only", 1.0, True),
            }
            for view, zoom, surface in (all_views[v] for v in views):
                la, pos = home[1], home[0]
                c.position = tuple(la + (pos - la) * zoom)
                if surface != app.surface_only.value:
                    app.surface_only.value = surface
                    app._frames_of = None
                    app._upload_frames()
                    page.wait_for_function(JS_HAS, arg=last, timeout=300_000, polling=100)
                page.wait_for_timeout(1500)
                page.evaluate(JS_LISTEN)
                res_view = {}
                for mode, n_sw, gap_ms in (
                    ("back-to-back", min(switches, frames - 1), 0),
                    ("isolated", min(max(5, switches // 3), frames - 1), 700),
                ):
                    app.frame_slider.value = 0
                    show_frame(0)
                    page.wait_for_timeout(1000)
                    box.focus()
                    app.frame_switches.clear()
                    rows, missed = [], 0
                    for k in range(1, n_sw + 1):
                        if gap_ms:
                            page.wait_for_timeout(gap_ms)  # let the previous switch's renders finish
                        names = [f"/frames/f{k:04d}", f"/frames_lod/f{k:04d}"]
                        page.evaluate(JS_ARM, {"names": names, "full": names[0] if gap_ms else None})
                        server_at.clear()
                        page.keyboard.press("ArrowUp")
                        r = page.evaluate(JS_RESULT, {"timeout": timeout_ms})
                        if r["shown"] is None or r["t0"] is None:
                            missed += 1
                            continue
                        t0 = r["t0"]
                        srv = server_at[0] - r["origin"] - t0 if server_at else float("nan")
                        rows.append(
                            {
                                "shown": r["shown"] - t0,
                                "full": r["fullShown"] - t0 if r["fullShown"] is not None else float("nan"),
                                "server": srv,
                                "message": r["msg"] - t0 if r["msg"] is not None else float("nan"),
                                "render_start": r["start"] - t0 if r["start"] is not None else float("nan"),
                                "renders": r["renders"],
                            }
                        )
                    res_view[mode] = _stats(rows, missed, app.frame_switches)
                res_view["render_ms"] = page.evaluate(JS_RENDER_MS)
                results[view] = res_view
            del app.show_frame  # the class's method again
            # the floor: one render with no particles drawn (the grid, lights, clear and present)
            for node in [*app.frame_nodes, *app.lod_nodes, app.rest_node]:
                node.visible = False
            empty_ms = page.evaluate(JS_RENDER_MS)
            version = browser.version
            browser.close()
        import os

        return {
            "particles": int(studio.particles.n),
            "frames": frames,
            "views": results,
            "surface_particles": int(studio.particles.surface.sum()),
            "upload_s": upload_s,
            "upload_mb": float(frames * studio.particles.n * 15 / 1e6),
            "prepare_s": prep_s,
            "browser": f"chromium {version} headless, {' '.join(GL_MODES[gl])}",
            "gl": gl,
            "webgl_renderer": renderer,
            "point_shape": viewer_app.POINT_SHAPE,
            "point_shading": viewer_app.POINT_SHADING,
            "scrub_preview": bool(app.lod_nodes),
            "scrub_flush": flush,
            "empty_scene_render_ms": empty_ms,
            "viewport": list(viewport),
            "load_average": os.getloadavg(),
            "cpus": os.cpu_count(),
            "threshold_ms": 50.0,
        }
    finally:
        if app is not None:
            app.close()
            app.server.stop()
        shutil.rmtree(tmp, ignore_errors=True)


def _stats(rows: list[dict], missed: int, server_s) -> dict:
    def q(key):
        a = np.asarray([r[key] for r in rows], float)
        a = a[np.isfinite(a)]
        if not len(a):
            return {"median": None, "p90": None, "max": None}
        return {"median": float(np.median(a)), "p90": float(np.percentile(a, 90)), "max": float(np.max(a))}

    return {
        "switches": len(rows),
        "missed": missed,
        # keydown -> the new frame on screen (message round trip + render; the surface preview
        # when the app uses one)
        "shown_ms": q("shown"),
        # keydown -> the full cloud on screen (isolated switches only; = shown_ms without preview)
        "full_ms": q("full"),
        # where the time goes, each from the keydown: the server's slider callback starts; the
        # page receives the visibility batch; the render that draws the new frame starts
        "server_ms": q("server"),
        "message_ms": q("message"),
        "render_start_ms": q("render_start"),
        "renders_median": float(np.median([r["renders"] for r in rows])) if rows else float("nan"),
        "server_ms_median": float(np.median(np.asarray(server_s) * 1000)) if len(server_s) else float("nan"),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m app.viewer.bench_scrub", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("--particles", type=int, default=30_000)
    ap.add_argument("--frames", type=int, default=121)
    ap.add_argument("--switches", type=int, default=60)
    ap.add_argument("--views", default="default,zoomed,surface", help="comma-separated subset")
    ap.add_argument("--gl", default="disable-gpu", choices=sorted(GL_MODES), help="how Chromium draws WebGL")
    ap.add_argument("--point-shape", help="experiment: another viser point_shape than the app's")
    ap.add_argument("--point-shading", help="experiment: another viser point_shading than the app's")
    ap.add_argument("--no-preview", action="store_true", help="for comparison: no surface preview")
    ap.add_argument("--no-flush", action="store_true", help="for comparison: no immediate send")
    ap.add_argument("--out", default="test-artifacts/bench_scrub.json")
    a = ap.parse_args(argv)
    if not Path(CHROMIUM).exists():
        print(f"{CHROMIUM} is missing", file=sys.stderr)
        return 1
    res = run(
        a.particles,
        a.frames,
        a.switches,
        views=tuple(a.views.split(",")),
        gl=a.gl,
        point_shape=a.point_shape,
        point_shading=a.point_shading,
        preview=not a.no_preview,
        flush=not a.no_flush,
    )
    from app.io import write_json_atomic

    write_json_atomic(a.out, res)
    print(
        f"scrub: {res['particles']} particles x {res['frames']} frames ({res['upload_mb']:.0f} MB uploaded "
        f"in {res['upload_s']:.1f} s); {res['browser']} ({res['webgl_renderer']}), "
        f"{res['viewport'][0]}x{res['viewport'][1]}, points {res['point_shape']}/{res['point_shading']}; "
        f"load average {res['load_average'][0]:.1f} "
        f"on {res['cpus']} cpus"
    )
    print(
        f"  an empty scene (no particles) renders in ~{res['empty_scene_render_ms'] or float('nan'):.0f} ms"
    )
    for view, vv in res["views"].items():
        print(f"  {view}: one render of the scene ~{vv['render_ms'] or float('nan'):.0f} ms")
        for mode in ("back-to-back", "isolated"):
            v = vv[mode]
            s, f = v["shown_ms"], v["full_ms"]
            full = f" full cloud after {f['median']:.0f} ms;" if f["median"] is not None else ""
            parts = "; ".join(
                f"{label} {v[key]['median']:.0f}"
                for label, key in (
                    ("server", "server_ms"),
                    ("page has it", "message_ms"),
                    ("render starts", "render_start_ms"),
                )
                if v[key]["median"] is not None
            )
            print(
                f"    {mode}: keydown -> new frame on screen median {s['median']:.0f} ms, "
                f"p90 {s['p90']:.0f}, "
                f"max {s['max']:.0f} ({v['renders_median']:.0f} renders before it);{full} "
                f"server {v['server_ms_median']:.2f} ms; {v['switches']} switches, {v['missed']} missed"
            )
            print(f"      medians from keydown, ms: {parts}")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

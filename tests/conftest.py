import os
import sys
from pathlib import Path

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")
# every test fills its particles anew (tests/engine/test_fill_cache.py turns the fill cache on)
os.environ.setdefault("PHYSCHOREO_FILL_CACHE", "0")
ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


class FakeSim:
    """The one stand-in for an engine.simulation.Simulation in tests (no taichi, no grid).

    ``FakeSim(particles, fields, scene)``: moves every particle with its velocity plus the
    control's impulses, gravity and accelerations (pinned particles stop): enough for the
    rollout loop, the checkpoints and the viewer's wiring; no contacts unless scripted.
    ``FakeSim(n_objects, script)``: a contacts source only, for schedule tests; ``script(t)``
    returns (ground (O,) bool, touching: O sets) at the time ``t`` the test sets on it.
    """

    def __init__(self, particles=None, fields=None, scene=None, script=None, **_):
        import numpy as np

        if isinstance(particles, int):  # FakeSim(n_objects, script)
            n_obj, particles, script = particles, None, fields if script is None else script
        else:
            n_obj = len(particles.object_names) if particles is not None else 0
        self.n_obj = self.n_objects = n_obj
        self.script = script
        self.t = 0.0
        x = np.zeros((0, 3)) if particles is None else particles.x
        self.x = np.asarray(x, dtype=np.float64).copy()
        self.v = np.zeros_like(self.x)
        self.n = len(self.x)
        self.steps = 0
        self.built = {"backend": "fake"}
        self.object = None if particles is None else particles.object

    def max_dt(self, control) -> float:
        return 1.0 / 96.0

    def step(self, c, dt) -> None:
        import numpy as np

        self.v += c.impulse + dt * (np.asarray(c.gravity)[None] + c.accel)
        self.v[c.pinned] = 0.0
        self.x += dt * self.v
        self.steps += 1
        self.t += dt

    def get_state(self) -> dict:
        return {"x": self.x.copy(), "v": self.v.copy()}

    def set_state(self, s: dict) -> None:
        self.x, self.v = s["x"].copy(), s["v"].copy()

    def positions(self):
        import numpy as np

        return self.x.astype(np.float32)

    def velocities(self):
        import numpy as np

        return self.v.astype(np.float32)

    def finite(self) -> bool:
        import numpy as np

        return bool(np.isfinite(self.x).all())

    def contacts(self):
        import numpy as np

        from engine.control import ContactInfo

        if self.script is not None:
            g, touch = self.script(self.t)
            return ContactInfo(ground=np.asarray(g, bool), touching=[set(s) for s in touch])
        return ContactInfo(ground=np.zeros(self.n_obj, bool), touching=[set() for _ in range(self.n_obj)])

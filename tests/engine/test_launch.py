"""The cached launch (engine/mpm/_launch.py): a kept launch context sets only the scalars that
changed, and gives what Taichi's own call gives."""

import pytest  # no `from __future__ import annotations`: Taichi reads the kernel's annotations


@pytest.fixture(scope="module")
def kernel():
    from engine.runtime import init_taichi

    init_taichi("cpu")
    import taichi as ti

    @ti.kernel
    def affine(a: ti.f32, b: ti.f32, k: ti.i32) -> ti.types.vector(2, ti.f32):
        return ti.Vector([a * b + ti.cast(k, ti.f32), 1.0 / b])

    return affine


def test_kept_context_sets_only_new_scalars(kernel, monkeypatch):
    from engine.mpm._launch import CachedLaunch

    la = CachedLaunch(kernel, [2.0, 3.0, 1])
    if not (la.fast and la.reuse):
        pytest.skip("no kept launch context on this backend or Taichi version")
    calls = []
    orig = CachedLaunch._set

    def counted(self, *a, **kw):
        calls.append(a[4])  # the argument's position
        return orig(self, *a, **kw)

    monkeypatch.setattr(CachedLaunch, "_set", counted)
    assert la.launch() == (7.0, pytest.approx(1 / 3))
    assert len(calls) == 3  # the first launch fills the context
    calls.clear()
    assert la.launch({0: 2.0, 1: 3.0, 2: 1}) == (7.0, pytest.approx(1 / 3))
    assert calls == []  # nothing new: nothing set
    assert la.launch({0: 4.0, 2: 1}) == (13.0, pytest.approx(1 / 3))
    assert calls == [0]
    calls.clear()
    # 0.0 and -0.0 compare equal but differ: 1 / b tells them apart
    assert la.launch({1: 0.0})[1] == float("inf")
    assert la.launch({1: -0.0})[1] == float("-inf")
    assert calls == [1, 1]
    # what was set stays set: the same as Taichi's own call with every argument
    assert la.launch({0: 1.5, 1: 2.0, 2: -3}) == tuple(float(x) for x in kernel(1.5, 2.0, -3))
    assert la.launch(result=False) is None

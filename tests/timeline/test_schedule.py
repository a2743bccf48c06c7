"""Property tests of the schedule: exponential law, step splitting, the bound, ratios, monotonicity."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from engine.materials import wave_speed_sq
from timeline import load_timeline
from timeline.schedule import TimelineController, relax, wave_speed_sq_max

from .tl_util import FakeSim, run, two_blocks, write

SETTINGS = settings(max_examples=40, deadline=None)

log_E = st.floats(2.0, 10.5).map(lambda x: 10.0**x)
log_rho = st.floats(0.0, 4.3).map(lambda x: 10.0**x)
nus = st.floats(-0.5, 0.49)
taus = st.floats(1e-3, 0.3)


def controller(tmp_path, text, c_max=None, **kw):
    p, f, s = two_blocks(c_max=c_max)
    tl = load_timeline(write(tmp_path, text), s, p)
    return TimelineController(tl, p, f, s, **kw), p, f, s


def jelly_set(E, nu, rho, tau, t=0.0, target="jelly"):
    return (
        f"keyframes:\n  - t: {t!r}\n    target: {target}\n"
        f"    set: {{E: {E!r}, nu: {nu!r}, rho: {rho!r}}}\n    tau: {tau!r}\n"
    )


#: a jelly part and the block's surface edited to unrelated values, under any bound
BOUND_CASES = given(
    E=log_E,
    E2=log_E,
    nu=st.floats(-0.9, 0.4999),
    rho=st.floats(-2.0, 4.3).map(lambda x: 10.0**x),
    tau=st.floats(0.0, 0.2),
    c_max=st.floats(1.0, 500.0),
    dt=st.floats(1e-4, 2e-2),
)


def jelly_and_block_edits(E, nu, rho, tau, E2) -> str:
    return jelly_set(E, nu, rho, tau, target="jelly/top") + (
        f"  - t: 0.01\n    target: block\n    region: surface\n    set: {{E: {E2!r}}}\n    tau: {tau!r}\n"
    )


@SETTINGS
@given(E=log_E, nu=nus, rho=log_rho, tau=taus, dts=st.lists(st.floats(0.002, 0.7), min_size=1, max_size=8))
def test_five_tau_within_one_percent(tmp_path_factory, E, nu, rho, tau, dts):
    tmp = tmp_path_factory.mktemp("p")
    ctrl, p, f, s = controller(tmp, jelly_set(E, nu, rho, tau))
    sel = p.object == 0
    E0, nu0, rho0 = float(f.E[sel][0]), float(f.nu[sel][0]), float(f.rho[sel][0])
    t, i = 0.0, 0
    while t < 5 * tau:  # uneven adaptive steps, cycling through dts, ending exactly at 5 tau
        h = min(dts[i % len(dts)] * tau, 5 * tau - t)  # steps of 0.2% to 70% of tau
        ctrl.begin_step(t, None)
        c = ctrl.control(t, h)
        ctrl.commit(t, h)
        t += h
        i += 1
    th = ctrl.smoothed()
    for q, v0, v in (("E", E0, E), ("nu", nu0, nu), ("rho", rho0, rho)):
        got = th[q][sel]
        assert np.all(np.abs(got - v) <= 0.01 * abs(v0 - v) + 1e-12 * abs(v)), q
        # exactly the law: theta(t) = target + (theta0 - target) exp(-t / tau)
        np.testing.assert_allclose(got, v + (v0 - v) * math.exp(-5.0), rtol=1e-9, atol=1e-12 * abs(v))
    # no bound (c_max None): the Control carries the smoothed values themselves
    np.testing.assert_allclose(c.E[sel], th["E"][sel], rtol=1e-6)
    np.testing.assert_allclose(c.rho[sel], th["rho"][sel], rtol=1e-6)


@SETTINGS
@given(E=log_E, nu=nus, rho=log_rho, tau=taus, dt=st.floats(1e-5, 5e-2), warm=st.floats(0.0, 0.2))
def test_two_half_steps_equal_one_step(tmp_path_factory, E, nu, rho, tau, dt, warm):
    tmp = tmp_path_factory.mktemp("p")
    text = jelly_set(E, nu, rho, tau)
    a, p, _, _ = controller(tmp, text, c_max=30.0)
    b, _, _, _ = controller(tmp, text, c_max=30.0)
    for ctrl in (a, b):  # identical history first
        if warm > 0:
            ctrl.begin_step(0.0, None)
            ctrl.control(0.0, warm)
            ctrl.commit(0.0, warm)
    t0 = warm
    a.begin_step(t0, None)
    a.control(t0, dt)
    a.commit(t0, dt)
    for k in range(2):
        tk = t0 + k * dt / 2
        b.begin_step(tk, None)
        b.control(tk, dt / 2)
        b.commit(tk, dt / 2)
    sa, sb = a.smoothed(), b.smoothed()
    for q in sa:
        scale = max(np.abs(sa[q]).max(), {"E": E, "nu": abs(nu), "rho": rho}[q], 1e-3 if q == "nu" else 0)
        np.testing.assert_allclose(sa[q], sb[q], rtol=1e-9, atol=1e-12 * scale)
    # and the bounded values agree too
    ca, cb = a.current(), b.current()
    np.testing.assert_allclose(ca.E, cb.E, rtol=1e-5)
    assert ca.scale == pytest.approx(cb.scale, rel=1e-6)


@SETTINGS
@BOUND_CASES
def test_no_step_exceeds_bound_and_ratios_kept(tmp_path_factory, E, E2, nu, rho, tau, c_max, dt):
    tmp = tmp_path_factory.mktemp("p")
    text = jelly_and_block_edits(E, nu, rho, tau, E2)
    ctrl, p, f, s = controller(tmp, text, c_max=c_max)
    limit = c_max * c_max * (1 + 1e-6)
    for _, c in run(ctrl, 0.08, dt):
        assert wave_speed_sq_max(c) <= limit
        assert 0 < c.scale <= 1.0
    # ratios: every effective E is the same multiple s of its smoothed value
    c = ctrl.current()
    th = ctrl.smoothed()
    np.testing.assert_allclose(c.E / th["E"], c.scale, rtol=2e-6)
    i, j = np.argmax(th["E"]), np.argmin(th["E"])
    assert c.E[i] / c.E[j] == pytest.approx(th["E"][i] / th["E"][j], rel=1e-5)
    c2 = wave_speed_sq(c.E.astype(np.float64), c.nu, c.rho)
    assert c2.max() <= limit


@SETTINGS
@given(
    E=log_E,
    rho=log_rho,
    tau=st.floats(1e-3, 0.2),
    dts=st.lists(st.floats(1e-4, 3e-2), min_size=1, max_size=5),
)
def test_transitions_are_monotone(tmp_path_factory, E, rho, tau, dts):
    tmp = tmp_path_factory.mktemp("p")
    ctrl, p, f, s = controller(tmp, jelly_set(E, 0.45, rho, tau, t=0.02))
    sel = np.nonzero(p.object == 0)[0][0]
    seq = {"E": [], "nu": [], "rho": []}
    t, i = 0.0, 0
    while t < 0.3:
        h = dts[i % len(dts)]
        ctrl.begin_step(t, None)
        ctrl.control(t, h)
        ctrl.commit(t, h)
        t += h
        i += 1
        for q, v in ctrl.smoothed().items():
            seq[q].append(v[sel])
    for q, target in (("E", E), ("nu", 0.45), ("rho", rho)):
        d = np.diff(np.asarray(seq[q]))
        v = np.asarray(seq[q])
        sign = np.sign(target - v[0]) if v[0] != target else 0
        assert np.all(d * sign >= -1e-12 * abs(target)), q  # never moves away from the target
        lo, hi = min(v[0], target), max(v[0], target)
        assert np.all((v >= lo * (1 - 1e-12)) & (v <= hi * (1 + 1e-12))), q  # never overshoots


def test_relax_matches_paper_formula():
    th, tg, tau, dt = 3.0, 7.0, 0.1, 0.013
    g = 1 - math.exp(-dt / tau)
    assert relax(th, tg, tau, dt) == pytest.approx((1 - g) * th + g * tg, rel=1e-15)
    assert relax(th, tg, 0.0, dt) == tg


def test_control_is_pure_in_trial_dt(tmp_path):
    """control() twice with different dt, then commit with the second: as if only the second."""
    text = jelly_set(1e6, 0.4, 500.0, 0.05)
    a, *_ = controller(tmp_path, text, c_max=30.0)
    b, *_ = controller(tmp_path, text, c_max=30.0)
    for t in (0.0, 0.004, 0.008):
        a.begin_step(t, None)
        b.begin_step(t, None)
        a.control(t, 0.01)
        ca = a.control(t, 0.004)
        cb = b.control(t, 0.004)
        np.testing.assert_array_equal(ca.E, cb.E)
        a.commit(t, 0.004)
        b.commit(t, 0.004)
    for q, v in a.smoothed().items():
        np.testing.assert_array_equal(v, b.smoothed()[q])


def test_keyframe_between_steps_follows_law_from_its_own_time(tmp_path):
    """A keyframe at t = 0.013 with steps of 0.005: the law holds from 0.013, not from 0.015."""
    ctrl, p, f, _ = controller(tmp_path, jelly_set(2e4, 0.3, 1000.0, 0.05, t=0.013))
    run(ctrl, 0.1, 0.005)
    got = ctrl.smoothed()["E"][p.object == 0]
    want = 2e4 + (1e4 - 2e4) * math.exp(-(0.1 - 0.013) / 0.05)
    np.testing.assert_allclose(got, want, rtol=1e-9)
    assert np.all(ctrl.smoothed()["E"][p.object == 1] == 1e6)


def test_state_round_trip(tmp_path):
    text = jelly_set(1e6, 0.4, 500.0, 0.05) + "  - t: 0.05\n    target: block\n    impulse: [0, 0, 1]\n"
    a, *_ = controller(tmp_path, text, c_max=30.0)
    run(a, 0.03, 0.005)
    s = a.get_state()
    tail_a = [c.E.copy() for _, c in run_from(a, 0.03, 0.1, 0.005)]
    a.set_state(s)
    tail_b = [c.E.copy() for _, c in run_from(a, 0.03, 0.1, 0.005)]
    assert len(tail_a) == len(tail_b)
    for x, y in zip(tail_a, tail_b, strict=True):
        np.testing.assert_array_equal(x, y)


def run_from(ctrl, t0, t1, dt, sim=None):
    t, out = t0, []
    while t < t1 - 1e-12:
        ctrl.begin_step(t, sim)
        c = ctrl.control(t, dt)
        ctrl.commit(t, dt)
        t += dt
        out.append((t, c))
    return out


def test_fake_sim_unused():
    assert FakeSim(2).contacts().ground.shape == (2,)


TARGETS = ["*", "jelly", "jelly/top", "jelly/bottom", "block"]
REGIONS = ["all", "surface", "interior"]


@st.composite
def random_timelines(draw):
    n = draw(st.integers(1, 5))
    kfs = []
    for _ in range(n):
        kfs.append(
            {
                "t": draw(st.sampled_from([0.0, 0.01, 0.02, 0.035, 0.05, 0.0123])),
                "target": draw(st.sampled_from(TARGETS)),
                "region": draw(st.sampled_from(REGIONS)),
                "E": draw(log_E),
                "tau": draw(st.sampled_from([0.0, 0.005, 0.02, 0.1])),
            }
        )
    return kfs


def reference_E(kfs, particles, fields, i, T):
    """Closed form of the documented law for particle i at time T (before the bound)."""
    from timeline.schema import Keyframe

    order = sorted(
        range(len(kfs)),
        key=lambda j: (
            kfs[j]["t"],
            Keyframe(index=0, line=None, t=0.0, target=kfs[j]["target"], region=kfs[j]["region"]).specificity,
            j,
        ),
    )
    pname = particles.part_names[particles.part[i]]
    oname = particles.object_names[particles.object[i]]
    v, t_prev, target, tau = float(fields.E[i]), 0.0, float(fields.E[i]), 0.0
    for j in order:
        k = kfs[j]
        if k["t"] > T:
            break
        hit = k["target"] in ("*", oname, pname)
        reg = k["region"] == "all" or (k["region"] == "surface") == bool(particles.surface[i])
        if not (hit and reg):
            continue
        # advance to the keyframe's time under the old target, then switch
        if tau > 0:
            v = target + (v - target) * math.exp(-(k["t"] - t_prev) / tau)
        t_prev, target, tau = k["t"], k["E"], k["tau"]
        if tau == 0:
            v = target
    if tau > 0:
        v = target + (v - target) * math.exp(-(T - t_prev) / tau)
    return v


@SETTINGS
@given(
    kfs=random_timelines(),
    dts=st.lists(st.floats(5e-4, 1e-2), min_size=1, max_size=4),
    c_max=st.floats(5, 100),
)
def test_random_timelines_follow_the_law_and_the_bound(tmp_path_factory, kfs, dts, c_max):
    tmp = tmp_path_factory.mktemp("p")
    lines = ["keyframes:"]
    for k in kfs:
        lines += [
            f"  - t: {k['t']!r}",
            f"    target: '{k['target']}'",
            f"    region: {k['region']}",
            f"    set: {{E: {k['E']!r}}}",
            f"    tau: {k['tau']!r}",
        ]
    p, f, s = two_blocks(c_max=c_max)
    try:
        tl = load_timeline(write(tmp, "\n".join(lines) + "\n"), s, p)
    except Exception as exc:  # contradictory random keyframes are rejected by design
        assert "contradicts" in str(exc)
        return
    ctrl = TimelineController(tl, p, f, s)
    t, i = 0.0, 0
    limit = c_max * c_max * (1 + 1e-6)
    while t < 0.08 - 1e-12:
        h = min(dts[i % len(dts)], 0.08 - t)
        ctrl.begin_step(t, None)
        c = ctrl.control(t, h)
        ctrl.commit(t, h)
        t += h
        i += 1
        assert wave_speed_sq_max(c) <= limit
    th = ctrl.smoothed()["E"]
    rng = np.random.default_rng(0)
    for idx in rng.choice(p.n, size=12, replace=False):
        want = reference_E(kfs, p, f, int(idx), t)
        assert th[idx] == pytest.approx(want, rel=1e-6), idx
    c = ctrl.current()
    np.testing.assert_allclose(c.E, th * c.scale, rtol=2e-6)


@SETTINGS
@BOUND_CASES
def test_clamp_bound_scales_only_what_exceeds_it(tmp_path_factory, E, E2, nu, rho, tau, c_max, dt):
    """sim.bound: clamp: every particle's effective wave speed is min(c_p, c_max); a particle
    below the bound keeps its smoothed E exactly, whatever its neighbours' stiffness; the
    reported scale is the smallest particle scale."""
    tmp = tmp_path_factory.mktemp("p")
    text = jelly_and_block_edits(E, nu, rho, tau, E2)
    p, f, s = two_blocks(c_max=c_max, bound="clamp")
    tl = load_timeline(write(tmp, text), s, p)
    ctrl = TimelineController(tl, p, f, s)
    limit = c_max * c_max * (1 + 1e-6)
    for _, c in run(ctrl, 0.08, dt):
        assert wave_speed_sq_max(c) <= limit
    c = ctrl.current()
    th = ctrl.smoothed()
    c2 = wave_speed_sq(th["E"], c.nu.astype(np.float64), c.rho.astype(np.float64))
    want = th["E"] * np.minimum(1.0, c_max * c_max / (c2 + 1e-12))
    np.testing.assert_allclose(c.E, want, rtol=2e-6)
    below = c2 < 0.99 * c_max * c_max
    np.testing.assert_allclose(c.E[below], th["E"][below], rtol=1e-6)
    assert c.scale == pytest.approx(float(np.min(c.E / th["E"])), rel=2e-6)


def test_clamp_keeps_a_soft_jelly_next_to_a_stiff_block():
    """The README's case: jelly (1e4 Pa) beside a block whose wave speed is above c_max. Shared:
    the jelly is softened by the block's factor; clamp: only the block is."""
    from engine.control import StaticController, bounded_E

    for bound in ("shared", "clamp"):
        p, f, s = two_blocks(c_max=5.0, bound=bound)
        c = StaticController(p, f, s).control(0.0, 0.0)
        jelly, block = p.object == 0, p.object == 1
        c2_block = wave_speed_sq(f.E[block], f.nu[block], f.rho[block]).max()
        s_block = 25.0 / c2_block
        assert s_block < 0.2  # the block is well above the bound
        np.testing.assert_allclose(c.E[block], f.E[block] * s_block, rtol=1e-5)
        jelly_scale = (c.E[jelly] / f.E[jelly]).max()
        if bound == "shared":
            assert jelly_scale == pytest.approx(s_block, rel=1e-5)
        else:
            assert jelly_scale == pytest.approx(1.0)
        assert c.scale == pytest.approx(s_block, rel=1e-5)
        Eb, sc = bounded_E(f.E, f.nu, f.rho, f.material, None, bound)
        assert sc == 1.0 and np.array_equal(Eb, f.E.astype(np.float32))


def test_bounds_over_a_mix_with_rigid_particles_equal_those_over_the_others_alone():
    """bounded_E ("clamp") and max_wave_speed_sq compute every particle's value and leave the
    rigid ones out afterwards: the bits equal those over the other particles gathered, whatever
    the rigid particles' own values (nu 0.5, rho 0, NaN)."""
    from engine.control import bounded_E
    from engine.materials import MATERIAL_ID, RIGID, clamp_scales, max_wave_speed_sq, stiffness_factor

    rng = np.random.default_rng(7)
    n = 4000
    E = (10.0 ** rng.uniform(2, 12, n)).astype(np.float32)
    nu = rng.uniform(0.0, 0.49, n).astype(np.float32)
    rho = rng.uniform(1.0, 2e4, n).astype(np.float32)
    for share in (0.0, 0.1, 1.0):
        mat = np.where(rng.random(n) < share, RIGID, MATERIAL_ID["elastic"]).astype(np.int8)
        rigid = mat == RIGID
        nu_r, rho_r = nu.copy(), rho.copy()
        nu_r[rigid], rho_r[rigid] = 0.5, 0.0
        E_r = E.copy()
        E_r[np.flatnonzero(rigid)[:3]] = np.nan
        keep = ~rigid
        with np.errstate(divide="ignore"):  # the rigid particles' nu 0.5
            f_all = stiffness_factor(nu_r)
        for factor in (None, f_all):
            Eb, s = bounded_E(E_r, nu_r, rho_r, mat, 30.0, "clamp", factor)
            fk = None if factor is None else factor[keep]
            sp = np.ones(n)
            if keep.any():
                sp[keep] = clamp_scales(E_r[keep], nu_r[keep], rho_r[keep], 30.0, fk)
            assert np.array_equal(Eb[keep], (E_r * sp).astype(np.float32)[keep])
            assert np.array_equal(Eb[rigid], E_r[rigid], equal_nan=True)
            assert s == float(sp.min(initial=1.0))
            want = float(np.max(wave_speed_sq(E_r[keep], nu_r[keep], rho_r[keep], fk))) if keep.any() else 0.0
            assert max_wave_speed_sq(E_r, nu_r, rho_r, mat, factor) == want

"""The warm active-set path of BoxQp (laws.QpSettings.warm_active_set, the inner loop's
default) gives the same answer as ProxQP + polish, exact (BVLS), inside the box."""
import dataclasses

import numpy as np
import scipy.optimize

from tdcqp_core import quaternion as quat
from tdcqp_core.vehicle import load_vehicle
from tdcqp_inner import laws
from tdcqp_inner.params import default_inner_params

import oracles

VEH = load_vehicle()
P = default_inner_params()
GBAR = np.array(P.effective_gbar())


def make_qp(settings):
    h_scale = laws.qp_scale(GBAR, VEH.allocation_matrix(), np.ones(6), np.full(6, 1e-8))
    return laws.BoxQp(6, VEH.u_max - VEH.u_min, h_scale, settings)


def bvls(H, g, lo, hi):
    L = np.linalg.cholesky(H)
    b = -np.linalg.solve(L, 0.5 * g)
    return scipy.optimize.lsq_linear(L.T, b, bounds=(lo, hi), method="bvls", tol=1e-14).x


def test_warm_active_set_equals_proxqp_polish_and_exact():
    rng = np.random.default_rng(21)
    G = VEH.allocation_matrix()
    ref_qp = make_qp(laws.QpSettings())
    warm_qp = make_qp(laws.QpSettings(warm_active_set=True))
    methods = set()
    q = rng.standard_normal(4)
    u0 = rng.uniform(VEH.u_min, VEH.u_max, 6)
    for k in range(600):
        # a slowly moving sequence (like the loop's ticks) with jumps now and then
        if k % 50 == 0:
            q = rng.standard_normal(4)
            u0 = rng.uniform(VEH.u_min - 500.0, VEH.u_max + 500.0, 6)
        q = q + 0.01 * rng.standard_normal(4)
        R = quat.to_rotation_matrix(q / np.linalg.norm(q))
        u0 = u0 + 20.0 * rng.standard_normal(6)
        x0 = rng.standard_normal(6) * 2.0
        nu = rng.standard_normal(6) * (30.0 if (k // 25) % 2 else 0.5)
        Gt = oracles.tdc_gain_matrix(GBAR, R, G)
        u_ref, r_ref = oracles.law_tdcqp(ref_qp, Gt, np.ones(6), np.full(6, 1e-8), u0, x0, nu, VEH.u_min, VEH.u_max)
        u_w, r_w = oracles.law_tdcqp(warm_qp, Gt, np.ones(6), np.full(6, 1e-8), u0, x0, nu, VEH.u_min, VEH.u_max)
        methods.add(r_w.method)
        assert r_w.status == laws.QP_SOLVED and r_w.polished
        assert np.all(u_w >= VEH.u_min - 1e-9) and np.all(u_w <= VEH.u_max + 1e-9)
        assert np.max(np.abs(u_w - u_ref)) < 1e-6
        H, g = oracles.qp_matrices(Gt, np.ones(6), np.full(6, 1e-8), x0, nu)
        lo, hi = oracles.qp_bounds(u0, VEH.u_min, VEH.u_max)
        assert np.max(np.abs(r_w.du - bvls(H, g, lo, hi))) < 1e-3
        if r_w.method == "active_set":
            assert r_w.iterations == 0
    assert {"unconstrained", "active_set"} <= methods


def test_warm_active_set_in_the_loop_changes_no_command():
    from tdcqp_bench.bench import fly_inner_raw

    def setting(on):
        def hook(loop):
            loop.qp.settings = dataclasses.replace(loop.qp.settings, warm_active_set=on)
        return hook
    cmds = {}
    for name, hook in (("proxqp", setting(False)), ("warm", setting(True))):
        seen = []

        def rec(loop, hook=hook, seen=seen):
            if hook:
                hook(loop)
            orig = loop.step
            loop.step = lambda t: (lambda out: (seen.append(out.command_rad_s.copy()), out)[1])(orig(t))
        fly_inner_raw("tdcqp", "saturated", 2.0, loop_hook=rec)
        cmds[name] = np.array(seen)
    assert np.max(np.abs(cmds["proxqp"] - cmds["warm"])) < 1e-6

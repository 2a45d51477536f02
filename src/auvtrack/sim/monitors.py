"""Signals and monitors of a closed-loop run, recomputed at the log times from the logged
state with the run's own compiled wiring (:func:`auvtrack.sim.loop.control_signals`).

For the speed-gradient family (the adaptive law, the same law with adaptation off, and
computed torque, which is the law with frozen nominal matrices) the monitors of paper
Section 3 are recorded: the cost Q (8), the Lyapunov function V (14) with the ideal U_k*
taken from the plant, ||U_k - U_k*||_F per group, and every term of the identity

    V' = - eta~^T K_p eta~ - v~^T K_v v~                                  position, velocity
         + eta~^T [vc_n; 0] - v~^T M (d_true - d)                          current
         + v~^T tau_c                                                      cable
         + v~^T (tau_t - tau_cmd)                                          actuators
         + sum_{k frozen} v~^T (U_k - U_k*) phi_k                          frozen groups
         - sum_{k adapted} sigma_k <U_k - U_k*, U_k>_F                     leakage
           (with the robust modifications: sum_{k adapted} [v~^T (U_k - U_k*) phi_k
            + tr((U_k - U_k*)^T Gamma_k^-1 U_k')], U_k' the modified law's)
         - sum_k tr((U_k - U_k*)^T Gamma_k^-1 U_k*')                       time variation

which holds between parameter jumps (derivation note, "Lyapunov function (14)-(15)"; the
current, cable, actuator, frozen-group and leakage terms are the general forms of its
disturbance terms for this package's model, where eta' = J v + [vc_n; 0] with v relative to
the water, and d_true is v_virt' with the true current where the law's d assumes the known
one). U_17* = M'/2 makes the term v~^T (M'/2 - U_17*) v~ vanish identically.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from auvtrack.actuators.observer import C_SAT_TIME, N_CHAIN, Y_F
from auvtrack.control.speed_gradient import (
    N_U,
    VDOT_TERMS,
    ideal_matrices_into,
    regressors,
    robust_context,
    speed_gradient_robust,
    tracking_errors,
)
from auvtrack.dynamics import model as mdl
from auvtrack.dynamics.kinematics import rotation_nb
from auvtrack.dynamics.schedules import schedule_accel, schedule_rate, schedule_value
from auvtrack.guidance.reference import reference_eval
from auvtrack.sim.loop import (
    ALLOC_CONSTRAINED,
    B_ACTIVE,
    B_F,
    B_F_IDEAL,
    B_G3N,
    B_N,
    B_N_IDEAL,
    B_N_R,
    B_SAT,
    B_U_A,
    B_VA,
    F_ALLOC,
    F_SAMPLED,
    F_THRUST_CMD,
    N_BLOCKS,
    SIG_F,
    SIG_SCALE,
    SIG_TAU_CMD,
    SIG_TAU_T,
    U_OFFSET,
    control_signals,
)
from auvtrack.sim.result import Channel

__all__ = ["VDOT_TERMS"]

WRENCH_UNITS = "N,N,N,N m,N m,N m"
POSE_UNITS = "m,m,m,rad,rad,rad"
TWIST_UNITS = "m/s,m/s,m/s,rad/s,rad/s,rad/s"


#: The per-thruster signal blocks of :func:`_signals`, by name.
SIGNAL_BLOCKS = {
    "f": B_F,
    "n": B_N,
    "v_a": B_VA,
    "f_ideal": B_F_IDEAL,
    "n_ideal": B_N_IDEAL,
    "g3_n_ideal": B_G3N,
    "n_r": B_N_R,
    "u_a": B_U_A,
    "saturated": B_SAT,
    "active": B_ACTIVE,
}


@njit(cache=True)
def _signals_kernel(
    t_log: np.ndarray,
    x_log: np.ndarray,
    ctx: Any,
    wrenches: np.ndarray,
    scale: np.ndarray,
    blocks: np.ndarray,
    held: np.ndarray,
    produced: np.ndarray,
) -> None:
    """The loop's signals at every log point: wrenches (n, 5, 6) = tau_cmd, tau_t, tau_c;
    the current into wrenches[:, 3, :3]; the allocation scale (n,); the per-thruster
    blocks (n, N_BLOCKS, n_thr). ``held`` (n, 6) or (n, 7 + n_thr), when it has rows: the
    wrench a sampled controller had in effect at each point (the constant of the thrust
    schedule is set to it first; :mod:`auvtrack.sim.sampled`), then whether it commanded
    the thrusters directly (1.0) and their thrusts. A sampled compiled law (the loop's ``sampled``
    flag) is also evaluated at each point, its command (what it would command in
    continuous time, with its state as held) into wrenches[:, 4]. ``produced`` (n, n_thr):
    the full chains' own thrust output y_F before any fault gain (zeros for the other
    actuator modes)."""
    sig = ctx.signals
    flags = ctx.flags
    n_thr = blocks.shape[2]
    scratch = np.empty(x_log.shape[1])
    p0 = ctx.thrust[0]
    f_cmd = ctx.ctrl.f_cmd
    for i in range(t_log.shape[0]):
        t = t_log[i]
        if held.shape[0] > 0:
            for a in range(6):
                p0[a] = held[i, a]
            if held.shape[1] > 6:  # [wrench, per-thruster flag, thrusts]
                flags[F_THRUST_CMD] = int(held[i, 6])
                for j in range(n_thr):
                    f_cmd[j] = held[i, 7 + j]
        if flags[F_SAMPLED] == 1:
            flags[F_SAMPLED] = 0
            control_signals(t, t, x_log[i], ctx, scratch)
            flags[F_SAMPLED] = 1
            for a in range(6):
                wrenches[i, 4, a] = sig[SIG_TAU_CMD + a]
        control_signals(t, t, x_log[i], ctx, scratch)
        for a in range(6):
            wrenches[i, 0, a] = sig[SIG_TAU_CMD + a]
            wrenches[i, 1, a] = sig[SIG_TAU_T + a]
            wrenches[i, 2, a] = ctx.tau_c[a]
        for a in range(3):
            wrenches[i, 3, a] = ctx.vc_n[a]
        scale[i] = sig[SIG_SCALE]
        for b in range(N_BLOCKS):
            for j in range(n_thr):
                blocks[i, b, j] = sig[SIG_F + b * n_thr + j]
        for j in range(n_thr):
            produced[i, j] = ctx.chain.y[Y_F, j]


def _signals(
    ctx: Any, t_log: np.ndarray, x_log: np.ndarray, held: np.ndarray | None = None
) -> dict[str, np.ndarray]:
    n = t_log.shape[0]
    n_thr = ctx.actuators.f_max.shape[0]
    wrenches = np.zeros((n, 5, 6))
    scale = np.empty(n)
    blocks = np.empty((n, N_BLOCKS, n_thr))
    produced = np.empty((n, n_thr))
    # the recording pass evaluates the loop again: the constrained allocation's warm start
    # and counters are the run's, so they are put back afterwards (a run does not depend
    # on its log interval through them)
    saved = [a.copy() for a in ctx.alloc.mutable()]
    _signals_kernel(
        np.ascontiguousarray(t_log, dtype=float),
        np.ascontiguousarray(x_log, dtype=float),
        ctx,
        wrenches,
        scale,
        blocks,
        np.empty((0, 6)) if held is None else np.ascontiguousarray(held, dtype=float),
        produced,
    )
    for a, kept in zip(ctx.alloc.mutable(), saved, strict=True):
        a[...] = kept
    out = {
        "tau_cmd": wrenches[:, 0].copy(),
        "tau_t": wrenches[:, 1].copy(),
        "tau_c": wrenches[:, 2].copy(),
        "vc_n": wrenches[:, 3, :3].copy(),
        "tau_law": wrenches[:, 4].copy(),
        "scale": scale,
        "f_produced": produced,
    }
    assert len(SIGNAL_BLOCKS) == N_BLOCKS
    for key, b in SIGNAL_BLOCKS.items():
        out[key] = blocks[:, b, :].copy()
    return out


def fault_gains(faults: Any, t_log: np.ndarray, field: str = "gain") -> np.ndarray:
    """k_i at each log instant (n, n_thr) from the loop's fault table
    (:class:`auvtrack.sim.loop.FaultTable`, or the known gains of
    :class:`auvtrack.sim.loop.AllocationWork`), right-continuous like the loop's signals;
    ``field`` "offset": the offsets c_i [N] instead. On the segments of an efficiency
    ramp (a FaultTable's ``slope``) the gain is the ramp's, gain + slope (t - start), as the
    loop evaluates it."""
    t = np.asarray(t_log, dtype=float)
    rows = np.searchsorted(faults.times, t, side="right")
    out = np.asarray(getattr(faults, field))[rows].copy()
    slope = getattr(faults, "slope", None) if field == "gain" else None
    if slope is not None and np.any(slope != 0.0):
        r = np.asarray(slope)[rows]
        ramp = r != 0.0
        start = np.asarray(faults.times)[np.maximum(rows - 1, 0)]
        dt = np.broadcast_to((t - start)[:, None], r.shape)
        out[ramp] += r[ramp] * dt[ramp]
    return out


def actuator_channels(
    ctx: Any,
    t_log: np.ndarray,
    x_log: np.ndarray,
    f_max: np.ndarray | None,
    static: bool,
    held: np.ndarray | None = None,
    detector_on: bool = False,
) -> tuple[dict[str, Channel], dict[str, np.ndarray]]:
    """Commanded and applied wrench, and per-thruster thrust (and shaft rate, inflow);
    ``held``: the commands a sampled controller had in effect (:func:`_signals_kernel`)."""
    s = _signals(ctx, t_log, x_log, held)
    ch = {
        "tau_cmd_b": Channel(s["tau_cmd"], WRENCH_UNITS, ("wrench",), "commanded wrench"),
        "tau_t_b": Channel(s["tau_t"], WRENCH_UNITS, ("wrench",), "thrust wrench applied"),
    }
    if s["f"].shape[1]:
        ch["f_thr"] = Channel(
            s["f"], "N", ("thruster",), "thrust per thruster (delivered: after a fault's gain)"
        )
        ch["alloc_scale"] = Channel(
            s["scale"], "1", (), "saturation scale factor of the allocation (1: unsaturated)"
        )
        if f_max is not None:
            ch["f_max"] = Channel(
                np.broadcast_to(f_max, s["f"].shape).copy(), "N", ("thruster",), "thrust limit"
            )
        ch["fault_gain"] = Channel(
            fault_gains(ctx.faults, t_log),
            "1",
            ("thruster",),
            "fault gain k per thruster: delivered / produced thrust (1 healthy, 0 off; "
            "docs/faults.md)",
        )
        if np.any(ctx.faults.offset != 0.0):
            ch["fault_offset"] = Channel(
                fault_gains(ctx.faults, t_log, "offset"),
                "N",
                ("thruster",),
                "fault offset c per thruster: delivered = k produced + c (stuck, bias; "
                "docs/faults.md)",
            )
        if detector_on and np.any(ctx.alloc.offset != 0.0):
            ch["fault_offset_known"] = Channel(
                fault_gains(ctx.alloc, t_log, "offset"),
                "N",
                ("thruster",),
                "fault offset c_hat per thruster as the detector reports it to the allocation "
                "(docs/faults.md)",
            )
        if ctx.alloc.times.shape[0] or detector_on:
            ch["fault_gain_known"] = Channel(
                fault_gains(ctx.alloc, t_log),
                "1",
                ("thruster",),
                "fault gain k_hat per thruster as the detector reports it to the allocation "
                "(docs/faults.md)",
            )
        if ctx.alloc.detector.on[0] and "f_ideal" in s:
            ch["fault_residual"] = Channel(
                s["f"] - s["f_ideal"],
                "N",
                ("thruster",),
                "the observer-based detector's residual r = f_thr - f_ideal per thruster: "
                "delivered minus allocated (saturated) thrust (docs/faults.md)",
            )
        if ctx.flags[F_ALLOC] == ALLOC_CONSTRAINED:
            ch["alloc_active"] = Channel(
                s["active"],
                "1",
                ("thruster",),
                "working set of the constrained allocation: 0 free, -1 at the lower bound, "
                "1 at the upper bound, 2 fixed (docs/constrained-allocation.md)",
            )
        if static:
            ch["n_thr"] = Channel(s["n"], "rad/s", ("thruster",), "shaft rate per thruster")
            ch["v_a"] = Channel(s["v_a"], "m/s", ("thruster",), "axial inflow per thruster")
    return ch, s


def chain_channels(
    chain: Any, x_log: np.ndarray, s: dict[str, np.ndarray], f_max: np.ndarray
) -> dict[str, Channel]:
    """Full thruster dynamics: shaft rates (true, ideal, G3-filtered ideal, set-point),
    armature voltage, the thrust error Delta f (58) in N and in percent of the saturation
    thrust, and the time each thruster's voltage has been saturated."""
    n_thr = chain.n
    c0 = x_log.shape[1] - n_thr * N_CHAIN
    sat_time = x_log[:, c0 + C_SAT_TIME :: N_CHAIN][:, :n_thr].copy()
    # the chains' error: their own output (before a fault's gain; f_thr without faults)
    delta_f = s["f_produced"] - s["f_ideal"]
    th = ("thruster",)
    return {
        "n_thr": Channel(s["n"], "rad/s", th, "true shaft rate n_t per thruster"),
        "v_a": Channel(s["v_a"], "m/s", th, "axial inflow per thruster"),
        "f_ideal": Channel(s["f_ideal"], "N", th, "ideal thrust f_ideal (allocation)"),
        "n_ideal": Channel(s["n_ideal"], "rad/s", th, "ideal shaft rate (inverse of (39))"),
        "n_ideal_g3": Channel(s["g3_n_ideal"], "rad/s", th, "G3(s) n_ideal (paper Fig. 4)"),
        "n_r": Channel(s["n_r"], "rad/s", th, "shaft-rate set-point sent to the motor loop (57)"),
        "u_a": Channel(s["u_a"], "V", th, "armature voltage (saturated)"),
        "voltage_saturated": Channel(s["saturated"], "1", th, "1 while |u_c| > u_max"),
        "saturation_time": Channel(
            sat_time, "s", th, "time the armature voltage has been saturated so far"
        ),
        "delta_f": Channel(
            delta_f,
            "N",
            th,
            "thrust error f - f_ideal, eq. (58), of the chain's output (before a fault's gain)",
        ),
        "delta_f_pct": Channel(
            100.0 * delta_f / np.asarray(f_max)[None, :],
            "%",
            th,
            "thrust error in percent of the saturation thrust (paper Fig. 5)",
        ),
    }


@njit(cache=True)
def _speed_gradient_monitor(
    t_log: np.ndarray,
    x_log: np.ndarray,
    sched: Any,
    ref_tab: Any,
    kp: np.ndarray,
    kv: np.ndarray,
    gam: np.ndarray,
    gam_inv: np.ndarray,
    adapt: np.ndarray,
    sigma: np.ndarray,
    nu_e: np.ndarray,
    radius: np.ndarray,
    robust: np.ndarray,
    centre: np.ndarray,
    known_current: bool,
    vc_n: np.ndarray,
    tau_c: np.ndarray,
    tau_t: np.ndarray,
    tau_cmd: np.ndarray,
    sampled: bool,
    tau_law: np.ndarray,
    out_eta_r: np.ndarray,
    out_e: np.ndarray,
    out_ve: np.ndarray,
    out_q: np.ndarray,
    out_v: np.ndarray,
    out_u_err: np.ndarray,
    out_u_norm: np.ndarray,
    out_terms: np.ndarray,
    out_mismatch: np.ndarray,
) -> None:
    """The speed-gradient monitors at every log point, compiled: per point the tracking
    errors (9)-(10), the regressors, U_k* and U_k*' from the packed parameters and their
    rates, Q (8), V (14), ||U_k - U_k*||, the model mismatch and the terms of the V'
    identity (docs/controller.md). tests/sim/test_monitors.py holds the same computation
    in numpy, point by point, as its reference. With a robust modification on (``robust``
    not all zero) the leakage term is the general remainder of the adaptation,
    sum_{k adapted} [v~^T (U_k - U_k*) phi_k + tr((U_k - U_k*)^T Gamma_k^-1 U_k')], with
    U' of the modified law at the point (it is -sigma_k <U_k - U_k*, U_k> without them)."""
    modified = robust[0] != 0.0 or robust[1] != 0.0 or robust[2] != 0.0
    tau_m = np.empty(6)
    u_rate = np.empty(N_U * 36)
    n_p = sched[0].shape[0]
    p = np.empty(n_p)
    p_dot = np.empty(n_p)
    p_ddot = np.empty(n_p)
    ref = np.empty((4, 6))
    e = np.empty(6)
    v_virt = np.empty(6)
    ve = np.empty(6)
    d = np.empty(6)
    d_true = np.empty(6)
    jm = np.empty((6, 6))
    scratch = (np.empty(6), np.empty(6), np.empty(6), np.empty((6, 6)))
    phi = np.empty((N_U, 6))
    r_nb = np.empty((3, 3))
    vc_true = np.zeros(6)
    vc_known = np.zeros(6)
    k = np.empty(3)
    u_star = np.empty((N_U, 6, 6))
    u_dot = np.empty((N_U, 6, 6))
    du = np.empty((N_U, 6, 6))
    g_dot = np.empty((6, 6))
    for i in range(t_log.shape[0]):
        t = t_log[i]
        x = x_log[i]
        eta = x[0:6]
        nu = x[6:12]
        reference_eval(t, ref_tab[0], ref_tab[1], ref_tab[2], ref)
        rotation_nb(eta[3], eta[4], eta[5], r_nb)
        for a in range(3):
            vc_true[a] = r_nb[0, a] * vc_n[i, 0] + r_nb[1, a] * vc_n[i, 1] + r_nb[2, a] * vc_n[i, 2]
            vc_known[a] = vc_true[a] if known_current else 0.0
        tracking_errors(eta, nu, ref, kp, vc_known, e, v_virt, ve, d, jm)
        tracking_errors(
            eta, nu, ref, kp, vc_true, scratch[0], scratch[1], scratch[2], d_true, scratch[3]
        )
        for a in range(3):
            k[a] = jm[2, a]
        regressors(nu, k, d, ve, phi)
        schedule_value(
            t, t, sched[0], sched[1], sched[2], sched[3], sched[4], sched[5], sched[6], p
        )
        schedule_rate(
            t, t, sched[0], sched[1], sched[2], sched[3], sched[4], sched[5], sched[6], p_dot
        )
        schedule_accel(
            t, t, sched[0], sched[1], sched[2], sched[3], sched[4], sched[5], sched[6], p_ddot
        )
        ideal_matrices_into(p, p[mdl.P_G], u_star, p_dot)
        ideal_matrices_into(p_dot, p[mdl.P_G], u_dot, p_ddot)
        if modified and not sampled:
            speed_gradient_robust(
                eta,
                nu,
                ref,
                x[12 : 12 + 36 * N_U],
                kp,
                kv,
                gam,
                adapt,
                sigma,
                nu_e,
                radius,
                robust,
                centre,
                vc_known,
                tau_m,
                u_rate,
            )
        m = u_star[15]
        q = 0.0
        for a in range(6):
            out_eta_r[i, a] = ref[0, a]
            out_e[i, a] = e[a]
            out_ve[i, a] = ve[a]
            q += 0.5 * e[a] * e[a]
            for b in range(6):
                q += 0.5 * ve[a] * m[a, b] * ve[b]
        out_q[i] = q
        lyap = q
        t_frozen = 0.0
        t_leak = 0.0
        t_var = 0.0
        for a in range(6):
            out_mismatch[i, a] = 0.0
        for g in range(N_U):
            norm2 = 0.0
            unorm2 = 0.0
            for a in range(6):
                for b in range(6):
                    ug = x[12 + 36 * g + 6 * a + b]
                    du[g, a, b] = ug - u_star[g, a, b]
                    norm2 += du[g, a, b] * du[g, a, b]
                    unorm2 += ug * ug
            out_u_err[i, g] = math.sqrt(norm2)
            out_u_norm[i, g] = math.sqrt(unorm2)
            # tr(du^T Gamma^-1 du) and tr(du^T Gamma^-1 U*')
            for a in range(6):
                for b in range(6):
                    s = 0.0
                    for c in range(6):
                        s += gam_inv[g, a, c] * du[g, c, b]
                    g_dot[a, b] = s
            tr_v = 0.0
            tr_var = 0.0
            for a in range(6):
                for b in range(6):
                    tr_v += du[g, a, b] * g_dot[a, b]
            for a in range(6):
                for c in range(6):
                    for b in range(6):
                        tr_var += du[g, a, b] * gam_inv[g, a, c] * u_dot[g, c, b]
            lyap += 0.5 * tr_v
            t_var -= tr_var
            dphi_dot_ve = 0.0
            for a in range(6):
                s = 0.0
                for b in range(6):
                    s += du[g, a, b] * phi[g, b]
                out_mismatch[i, a] += s
                dphi_dot_ve += s * ve[a]
            if adapt[g] == 0.0 or sampled:
                # U_k' = 0 here (frozen; or constant between the samples of a sampled law)
                t_frozen += dphi_dot_ve
            elif modified:
                s = dphi_dot_ve
                for a in range(6):
                    for c in range(6):
                        for b in range(6):
                            s += du[g, a, b] * gam_inv[g, a, c] * u_rate[36 * g + 6 * c + b]
                t_leak += s
            else:
                s = 0.0
                for a in range(6):
                    for b in range(6):
                        s += du[g, a, b] * x[12 + 36 * g + 6 * a + b]
                t_leak -= sigma[g] * s
        out_v[i] = lyap
        t_pos = 0.0
        t_vel = 0.0
        t_cur = 0.0
        t_cab = 0.0
        t_act = 0.0
        t_samp = 0.0
        for a in range(6):
            for b in range(6):
                t_pos -= e[a] * kp[a, b] * e[b]
                t_vel -= ve[a] * kv[a, b] * ve[b]
                t_cur -= ve[a] * m[a, b] * (d_true[b] - d[b])
            t_cab += ve[a] * tau_c[i, a]
            t_act += ve[a] * (tau_t[i, a] - tau_cmd[i, a])
            if sampled:  # the held command against the law's at this state
                t_samp += ve[a] * (tau_cmd[i, a] - tau_law[i, a])
        for a in range(3):
            t_cur += e[a] * vc_n[i, a]
        out_terms[i, 0] = t_pos
        out_terms[i, 1] = t_vel
        out_terms[i, 2] = t_cur
        out_terms[i, 3] = t_cab
        out_terms[i, 4] = t_act
        out_terms[i, 5] = t_frozen
        out_terms[i, 6] = t_leak
        out_terms[i, 7] = t_var
        out_terms[i, 8] = t_samp


def speed_gradient_channels(
    vehicle: Any,
    reference: Any,
    controller: Any,
    t_log: np.ndarray,
    x_log: np.ndarray,
    sig: dict[str, np.ndarray],
    u_every: int = 1,
    index0: int = 0,
    gains: tuple[np.ndarray, ...] | None = None,
    sampled: bool = False,
) -> dict[str, Channel]:
    """Tracking errors, adaptive matrices, Q, V, ||U_k - U_k*|| and the V' terms; with
    ``sampled`` (the law run digitally) the U_k are constant between samples (their terms
    join ``frozen_groups``, no leakage term) and the held command differs from the law's at
    the current state (the ``sampling`` term); V jumps at every sample.

    The matrices U themselves (612 numbers a point) are kept at every ``u_every``-th log
    point only, counting from ``index0`` (the index of ``t_log[0]`` in the whole run);
    with ``u_every`` > 1 their channel carries its own instants. ``gains``: the arrays of
    ``controller.gains`` when the caller has them (they are validated when built)."""
    n = t_log.shape[0]
    if gains is None:
        gains = controller.gains.arrays() + robust_context(
            controller.gains, getattr(controller, "u0", None)
        )
    kp, kv, gam, adapt, sigma = gains[:5]
    if len(gains) > 5:
        nu_e, radius, robust, centre = gains[5:9]
    else:  # the robust modifications off
        nu_e, radius, robust, centre = (
            np.zeros(N_U),
            np.full(N_U, math.inf),
            np.zeros(3),
            np.zeros(36 * N_U),
        )
    eta_r = np.empty((n, 6))
    e_eta = np.empty((n, 6))
    v_err = np.empty((n, 6))
    q = np.empty(n)
    v_lyap = np.empty(n)
    u_err = np.empty((n, N_U))
    u_norm = np.empty((n, N_U))
    terms = np.empty((n, len(VDOT_TERMS)))
    mismatch = np.empty((n, 6))
    _speed_gradient_monitor(
        np.ascontiguousarray(t_log, dtype=float),
        np.ascontiguousarray(x_log, dtype=float),
        vehicle.schedule.arrays,
        reference.arrays,
        np.ascontiguousarray(kp),
        np.ascontiguousarray(kv),
        np.ascontiguousarray(gam, dtype=float),
        np.ascontiguousarray(np.linalg.inv(gam)),
        np.ascontiguousarray(adapt, dtype=float),
        np.ascontiguousarray(sigma, dtype=float),
        np.ascontiguousarray(nu_e, dtype=float),
        np.ascontiguousarray(radius, dtype=float),
        np.ascontiguousarray(robust, dtype=float),
        np.ascontiguousarray(centre, dtype=float),
        bool(controller.known_current),
        np.ascontiguousarray(sig["vc_n"]),
        np.ascontiguousarray(sig["tau_c"]),
        np.ascontiguousarray(sig["tau_t"]),
        np.ascontiguousarray(sig["tau_cmd"]),
        sampled,
        np.ascontiguousarray(sig["tau_law"]),
        eta_r,
        e_eta,
        v_err,
        q,
        v_lyap,
        u_err,
        u_norm,
        terms,
        mismatch,
    )
    keep_u = (index0 + np.arange(n)) % u_every == 0
    return {
        "eta_r_n": Channel(eta_r, POSE_UNITS, ("pose",), "reference pose eta_r"),
        "eta_err": Channel(
            e_eta, POSE_UNITS, ("pose",), "tracking error eta~ = eta - eta_r (yaw wrapped), eq. (9)"
        ),
        "nu_err": Channel(
            v_err, TWIST_UNITS, ("twist",), "velocity error v~ = v - J^-1 (eta_r' - K_p eta~)"
        ),
        "U": Channel(
            x_log[keep_u, U_OFFSET : U_OFFSET + 36 * N_U].reshape(-1, N_U, 6, 6).copy(),
            "SI",
            ("group", "row", "col"),
            "controller matrices U_1..U_17, eq. (12)"
            + ("" if u_every == 1 else f", at every {u_every}th log instant"),
            time=None if u_every == 1 else t_log[keep_u].copy(),
        ),
        "Q": Channel(q, "J", (), "cost Q, eq. (8)"),
        "V": Channel(v_lyap, "J", (), "Lyapunov function V, eq. (14), U_k* from the plant"),
        "u_error": Channel(u_err, "SI", ("group",), "||U_k - U_k*||_F per group"),
        "u_norm": Channel(
            u_norm, "SI", ("group",), "||U_k||_F per group (parameter drift, docs/controller.md)"
        ),
        "mismatch_b": Channel(
            mismatch,
            WRENCH_UNITS,
            ("wrench",),
            "model mismatch sum_k (U_k - U_k*) phi_k: the part of the plant the law has not "
            "learned along the run (identifiable, unlike ||U_k - U_k*||)",
        ),
        "vdot_terms": Channel(
            terms,
            "W",
            ("term",),
            "terms of the V' identity (docs/controller.md); their sum is dV/dt between jumps",
        ),
    }


def _tracking(reference: Any, t_log: np.ndarray, x_log: np.ndarray) -> dict[str, Channel]:
    """Reference and tracking error at the log points."""
    n = t_log.shape[0]
    eta_r = np.array([reference.evaluate(float(t))[0] for t in t_log]).reshape(n, 6)
    e = x_log[:, :6] - eta_r
    e[:, 5] = np.pi - (np.pi - e[:, 5]) % (2 * np.pi)  # (-pi, pi], like wrap_angle
    return {
        "eta_r_n": Channel(eta_r, POSE_UNITS, ("pose",), "reference pose eta_r"),
        "eta_err": Channel(e, POSE_UNITS, ("pose",), "tracking error eta - eta_r (yaw wrapped)"),
    }


def sampled_channels(
    reference: Any, t_log: np.ndarray, x_log: np.ndarray, ctrl: dict[str, np.ndarray]
) -> dict[str, Channel]:
    """Reference, tracking error and a sampled Python controller's own channels (each as
    ``ctrl.<name>``: the value it last reported at or before each log point; NaN before its
    first report)."""
    out = _tracking(reference, t_log, x_log)
    for name, data in ctrl.items():
        dims: tuple[str, ...] = () if data.ndim == 1 else ("dof",)
        out[f"ctrl.{name}"] = Channel(
            data.copy(), "", dims, "reported by the controller (held between samples)"
        )
    return out


def pid_channels(reference: Any, t_log: np.ndarray, x_log: np.ndarray) -> dict[str, Channel]:
    """Reference, tracking error and integral state of the PID baseline."""
    return {
        **_tracking(reference, t_log, x_log),
        "z_int": Channel(
            x_log[:, U_OFFSET : U_OFFSET + 6].copy(),
            "m s,m s,m s,rad s,rad s,rad s",
            ("pose",),
            "PID integral state",
        ),
    }

r"""Section 4: the potential ``V_a``, the ``H_a`` level sets, the energy flow that fixes the sign of
kappa, and the zero sets of the swing-up laws.

1. ``V_a(alpha)`` for several kappa, corrected (:func:`furuta.control.tecs.Va`) and as printed
   (:func:`furuta.control.tecs.Va_printed`, the potential for ``2 kappa``), and the level sets of
   ``H_a = alpha'^2/2 + V_a`` with the homoclinic orbit through upright, ``H_a = V_a(pi)``.
2. Invariance of ``H_a``: (a) along the reduced dynamics (24) integrated to round-off (the
   first line of (24) is ``H̃e = 0``, so ``alpha'' = -g H̃e(alpha, 0)`` by eq. 21, which reuses
   :func:`furuta.control.tecs.energy_rate_error`), for the corrected and the printed ``V_a``;
   (b) along
   the full sampled loop (eq. 1 plant, feedback linearization (2), ``k_theta = 0``), where the
   drift comes from the zero-order hold and shrinks with the sample period.
3. Energy flow (the sign of kappa): averaging
   (:func:`furuta.control.tecs.averaged_energy_rate`) over
   the free-pendulum orbit of energy ``H`` gives ``dH/dt = F(H)``; we solve that scalar
   ODE by quadrature, ``t(H) = int dH / F(H)``, and plot it over the energy (17) of the
   simulated swing-up.  Orbit average: with
   ``sin(alpha/2) = k sin(phi)``, ``k = sin(A/2)``, the free pendulum ``alpha'' = -beta sin
   alpha`` has ``alpha' = 2 sqrt(beta) k cos(phi)`` and ``dt = dphi / (sqrt(beta) sqrt(1 - k^2
   sin^2 phi))``, so a uniform grid in ``phi`` integrates the periodic average spectrally.
4. Zero sets at ``theta' = 0`` of the TECS new input (22), the TECS motor voltage (through
   (2)) and the Åström-Furuta pivot acceleration, to check "the controller [of [4]] becomes
   zero at alpha = pi/2 and alpha' = 0; the proposed one only at alpha = pi/2".
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from furuta.constants import CATCH
from furuta.control import tecs
from furuta.control.astrom import astrom_accel
from furuta.control.feedback_linearization import fl_voltage
from furuta.control.registry import DEFAULT_GAINS
from furuta.plant.dynamics import LP, LR, MP, VMAX, G
from furuta.studies.reproduce.common import ANALYSIS, columns, figure, plot_stride, run

KAPPAS = (-1.5, -1.15, 0.0, 1.15, 1.5)
LEVEL_KAPPAS = (-1.5, 0.0, 1.5)
K_THETA = 49.5
FLOW_KAPPA = 1.15  # printed magnitude of Figs. 3-5
T_FLOW = 12.0


# ---- energy flow -----------------------------------------------------------------------------
def orbit_average(fun, amplitude: float, pm, n: int = 256) -> float:
    """Time average of ``fun(alpha, alpha')`` over the free pendulum orbit of ``amplitude``."""
    k = np.sin(0.5 * amplitude)
    phi = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    sb = np.sqrt(tecs.beta(pm))
    alpha = 2.0 * np.arcsin(k * np.sin(phi))
    alpha_dot = 2.0 * sb * k * np.cos(phi)
    w = 1.0 / np.sqrt(1.0 - (k * np.sin(phi)) ** 2)  # dt/dphi up to the constant 1/sqrt(beta)
    return float(np.sum(fun(alpha, alpha_dot) * w) / np.sum(w))


def amplitude_of(H: float, pm) -> float:
    """Swing amplitude of the free pendulum with energy (17) ``H``."""
    mgl = pm[MP] * pm[LP] * pm[G]
    return float(np.arccos(np.clip(1.0 - H / mgl, -1.0, 1.0)))


def averaged_flow(H: float, kappa: float, k_theta: float, pm) -> float:
    """``F(H)``: the orbit average of :func:`furuta.control.tecs.averaged_energy_rate`."""
    A = amplitude_of(H, pm)
    if A <= 0.0:
        return 0.0
    return orbit_average(lambda a, ad: tecs.averaged_energy_rate(a, ad, kappa, k_theta, pm),
                         A, pm)


def predict_energy(H0: float, kappa: float, k_theta: float, pm, t_final: float,
                   n: int = 400) -> dict:
    """Solve the scalar averaged ODE ``dH/dt = F(H)`` from ``H0`` by quadrature,
    ``t(H) = int_{H0}^{H} dh / F(h)`` on a logarithmic grid, up to the catch energy (pumping)
    or ``t_final`` (damping)."""
    H_catch = tecs.energy_H(np.pi - CATCH, 0.0, pm)
    growing = averaged_flow(H0, kappa, k_theta, pm) > 0
    H_end = H_catch if growing else H0 * 1e-12
    H = np.geomspace(H0, H_end, n)
    F = np.array([averaged_flow(h, kappa, k_theta, pm) for h in H])
    # trapezoid in log H: dt = dH / F = H dlnH / F
    g = H / F
    t = np.concatenate([[0.0], np.cumsum(0.5 * (g[1:] + g[:-1]) * np.diff(np.log(H)))])
    keep = t <= t_final
    t_catch = float(t[-1]) if growing and t[-1] <= t_final else None
    return {"t": t[keep], "H": H[keep], "t_catch": t_catch}


# ---- zero sets ---------------------------------------------------------------------------------
def law_grids(pm, alpha: np.ndarray, alpha_dot: np.ndarray, kappa: float) -> dict:
    """TECS V̄ (22), TECS voltage (2)+(22) and Åström-Furuta pivot acceleration at theta' = 0."""
    vbar = np.empty((len(alpha_dot), len(alpha)))
    volt = np.empty_like(vbar)
    af = np.empty_like(vbar)
    y = np.zeros(4)
    k, n = DEFAULT_GAINS["af_k"], DEFAULT_GAINS["af_n"]
    for i, ad in enumerate(alpha_dot):
        for j, a in enumerate(alpha):
            y[1], y[3] = a, ad
            vb = tecs.tecs_vbar(a, 0.0, kappa, K_THETA, pm)
            vbar[i, j] = vb
            volt[i, j] = fl_voltage(y, vb, pm)
            af[i, j] = astrom_accel(y, k, n, pm)
    return {"vbar": vbar, "voltage": volt, "astrom": af}


def sign_changes(x: np.ndarray, v: np.ndarray) -> list[float]:
    """Locations (linear interpolation) where ``v`` changes sign along ``x``."""
    out = []
    for i in range(len(x) - 1):
        if v[i] == 0.0:
            out.append(float(x[i]))
        elif v[i] * v[i + 1] < 0.0:
            out.append(float(x[i] - v[i] * (x[i + 1] - x[i]) / (v[i + 1] - v[i])))
    return out


def compute(ctx) -> dict:
    pm = ctx.model(ANALYSIS)
    beta = float(tecs.beta(pm))
    alpha = np.linspace(-np.pi, np.pi, 721)
    # 1. potentials and derivatives: dVa/da = beta [1 + kappa Phi] sin a (first line of 24)
    pot = {k: tecs.Va(alpha, k, pm) for k in KAPPAS}
    pot_printed = {k: tecs.Va_printed(alpha, k, pm) for k in KAPPAS}
    rhs = {k: -pm[G] * tecs.energy_rate_error(alpha, np.zeros_like(alpha), k, pm) for k in KAPPAS}
    d = alpha[1] - alpha[0]
    # relative to beta; second-order central differences, so the corrected error is O(d^2)
    deriv_err = max(float(np.max(np.abs(np.gradient(pot[k], d)[2:-2] + rhs[k][2:-2]))) / beta
                    for k in KAPPAS)
    deriv_err_printed = max(float(np.max(np.abs(np.gradient(pot_printed[k], d)[2:-2]
                                                + rhs[k][2:-2]))) / beta for k in KAPPAS)
    homoclinic = {k: float(np.sqrt(2.0 * tecs.Va(np.pi, k, pm))) for k in KAPPAS}

    # 2a. invariance along (24), integrated to round-off
    inv = {}
    for k in (1.5, -1.5):
        sol = solve_ivp(lambda _t, z, k=k: [z[1], -pm[G] * tecs.energy_rate_error(
            z[0], 0.0, k, pm)], (0.0, 5.0), [2.0, 0.0], method="DOP853", rtol=1e-12,
            atol=1e-12)
        a, ad = np.ascontiguousarray(sol.y)  # contiguous rows (see common.columns)
        ha = tecs.Ha(a, ad, k, pm)
        hp = 0.5 * ad**2 + tecs.Va_printed(a, k, pm)
        inv[k] = {"corrected": float(np.ptp(ha) / abs(ha[0])),
                  "printed": float(np.ptp(hp) / abs(hp[0]))}
    # 2b. invariance along the sampled full loop (k_theta = 0), 1 kHz vs 10 kHz
    sampled, eq23 = {}, {}
    for k in (FLOW_KAPPA, -FLOW_KAPPA):
        for rate in (1000.0, 10000.0):
            r = ctx.simulate(run("tecs", preset=ANALYSIS, t_final=10.0, rate=rate, kappa=k,
                                 k_theta=0.0))
            _, al, _, ald = columns(r)
            ha = tecs.Ha(al, ald, k, pm)
            sampled[(k, rate)] = float(np.ptp(ha) / abs(ha[0]))
            if rate == 1000.0:  # eq. (23): law (22) makes H~e vanish
                aldd = r.alpha_ddot()
                eq23[k] = {
                    "rms_error": float(np.sqrt(np.mean(
                        tecs.energy_rate_error(al, aldd, k, pm) ** 2))),
                    "rms_desired": float(np.sqrt(np.mean(
                        tecs.desired_energy_rate(al, k, pm) ** 2)))}

    # 3. energy flow
    amps = np.linspace(0.05, np.pi - CATCH, 60)
    flow = {k: np.array([averaged_flow(tecs.energy_H(A, 0.0, pm), k, K_THETA, pm) for A in amps])
            for k in (FLOW_KAPPA, -FLOW_KAPPA)}
    sims, preds = {}, {}
    for k in (FLOW_KAPPA, -FLOW_KAPPA):
        r = ctx.simulate(run("tecs", preset=ANALYSIS, t_final=T_FLOW, kappa=k,
                             k_theta=K_THETA))
        sims[k] = r
        H0 = float(tecs.energy_H(r.alpha[0], r.x[0, 3], pm))
        preds[k] = predict_energy(H0, k, K_THETA, pm, T_FLOW)
    up = sims[-FLOW_KAPPA]
    t_sim = up.metrics["caught_at"]
    # eq. (18): H_e along (3) against -(Mp Lp Lr / (g J̄)) cos(a) V̄ (printed without the 1/g)
    # (samples before the catch where the voltage is not saturated, so that (2) is realised)
    swing = (up.t < (t_sim or T_FLOW)) & (np.abs(up.voltage) < 0.999 * pm[VMAX])
    _, up_al, up_thd, _ = columns(up)
    he = tecs.total_energy_rate(up_al, up.alpha_ddot(), pm)[swing]
    vbar = tecs.tecs_vbar(up_al, up_thd, -FLOW_KAPPA, K_THETA, pm)[swing]
    coef = pm[MP] * pm[LP] * pm[LR] / tecs.J_bar(pm)
    eq18 = {"rms_He": float(np.sqrt(np.mean(he**2))), "samples": int(np.sum(swing)),
            "max_err_corrected": float(np.max(np.abs(
                he + coef / pm[G] * np.cos(up.alpha[swing]) * vbar))),
            "max_err_printed": float(np.max(np.abs(he + coef * np.cos(up.alpha[swing]) * vbar)))}
    H_down = sims[FLOW_KAPPA]
    Hd = tecs.energy_H(*columns(H_down)[1::2], pm)
    pd = preds[FLOW_KAPPA]
    H_pred_end = float(np.interp(T_FLOW - 1.0, pd["t"], pd["H"]))
    H_sim_end = float(np.mean(Hd[(H_down.t >= T_FLOW - 1.5) & (H_down.t <= T_FLOW - 0.5)]))

    # 4. zero sets
    za = np.linspace(-np.pi, np.pi, 181)
    zd = np.linspace(-12.0, 12.0, 121)
    grids = law_grids(pm, za, zd, -1.5)
    row = int(np.argmin(np.abs(zd - 5.0)))
    col = int(np.argmin(np.abs(za - 0.5)))
    zeros = {name: {"along_alpha_at_alpha_dot_5": sign_changes(za, g[row]),
                    "along_alpha_dot_at_alpha_0.5": sign_changes(zd, g[:, col])}
             for name, g in grids.items()}

    facts = {
        "beta": beta,
        "Va_derivative_error_corrected": deriv_err,
        "Va_derivative_error_printed": deriv_err_printed,
        "homoclinic_speed_at_bottom": {str(k): v for k, v in homoclinic.items()},
        "invariance_reduced": {str(k): v for k, v in inv.items()},
        "invariance_sampled": {f"{k:+g}@{rate:g}Hz": v for (k, rate), v in sampled.items()},
        "flow_sign_printed": float(np.max(flow[FLOW_KAPPA])),  # <= 0: damping everywhere
        "flow_sign_corrected": float(np.min(flow[-FLOW_KAPPA])),  # >= 0: pumping everywhere
        "predicted_catch_time": preds[-FLOW_KAPPA]["t_catch"],
        "simulated_catch_time": t_sim,
        "printed_H_end_predicted": H_pred_end,
        "printed_H_end_simulated": H_sim_end,
        "H0": float(tecs.energy_H(0.1, 0.0, pm)),
        "zeros": zeros,
        "eq23_kt0": {f"{k:+g}": v for k, v in eq23.items()},
        "eq18": eq18,
    }
    return {"alpha": alpha, "pot": pot, "pot_printed": pot_printed, "pm": pm,
            "amps": amps, "flow": flow, "sims": sims, "preds": preds, "grids": grids,
            "za": za, "zd": zd, "facts": facts}


def render(ctx, data) -> None:
    f, pm, alpha = data["facts"], data["pm"], data["alpha"]
    beta = f["beta"]
    # -- potentials and level sets
    fig, axs = figure(1, 4, 15, 3.9)
    ax = axs[0, 0]
    colors = dict(zip(KAPPAS, ("tab:blue", "tab:cyan", "k", "tab:orange", "tab:red"),
                      strict=True))
    for k in KAPPAS:
        ax.plot(alpha, data["pot"][k] / beta, color=colors[k], lw=1.2, label=f"κ = {k:+g}")
        if k != 0:
            ax.plot(alpha, data["pot_printed"][k] / beta, color=colors[k], lw=0.8, ls=":")
    ax.set(xlabel="α [rad]", ylabel="V_a / β", title="V_a: corrected (solid), printed (dotted)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    aa = np.linspace(-1.25 * np.pi, 1.25 * np.pi, 151)
    dd = np.linspace(-30, 30, 121)
    A, D = np.meshgrid(aa, dd)
    for j, k in enumerate(LEVEL_KAPPAS, 1):
        ax = axs[0, j]
        H = tecs.Ha(A.ravel(), D.ravel(), k, pm).reshape(A.shape)  # the 1-D compilation
        hc = float(tecs.Va(np.pi, k, pm))
        ax.contour(A, D, H / beta, levels=np.linspace(0.1, 6, 14), colors="0.6",
                   linewidths=0.5)
        ax.contour(A, D, H, levels=[hc], colors="tab:red", linewidths=1.4)
        ax.plot([np.pi, -np.pi], [0, 0], "o", color="tab:red", ms=4)
        ax.set(xlabel="α [rad]", ylabel="α' [rad/s]",
               title=f"H_a level sets, κ = {k:+g}\nhomoclinic: α'(0) = "
                     f"{f['homoclinic_speed_at_bottom'][str(k)]:.2f} rad/s")
        ax.title.set_fontsize(9)
        ax.grid(alpha=0.3)
    fig.suptitle("Sec. 4: potential V_a of (24) and the H_a level sets (red: homoclinic orbit "
                 "through upright)", fontsize=10)
    inv = f["invariance_reduced"]
    smp = f["invariance_sampled"]
    caption = (
        "Left: V_a(α)/β for several κ (β = g/Le = "
        f"{beta:.1f} 1/s²). The printed V_a (dotted) is the potential for 2κ: its derivative "
        f"misses the first line of (24) by up to {f['Va_derivative_error_printed']:.3g} β, "
        f"the corrected one by {f['Va_derivative_error_corrected']:.1e} β (the finite-"
        "difference error). Right: level sets of H_a = α'²/2 + V_a; κ changes the homoclinic "
        "orbit (red) through upright: κ > 0 raises it, κ < 0 lowers it. Along (24) itself, "
        f"integrated to round-off from α = 2 rad, H_a drifts by {inv['1.5']['corrected']:.1e} "
        f"(κ = 1.5; printed V_a: {inv['1.5']['printed']:.2f}). Along the full sampled loop "
        "(paper-undamped preset, kθ = 0) the zero-order hold makes H_a drift by "
        f"{smp['+1.15@1000Hz']:.2f} in 10 s at 1 kHz and {smp['+1.15@10000Hz']:.3f} at 10 kHz "
        "(κ = +1.15), shrinking with the sample period.")
    ctx.save_figure(fig, "sec4_potential_levelsets", "Sec. 4: V_a and H_a level sets", caption,
                    "section4")
    ctx.save_csv("sec4_potential_levelsets",
                 ["alpha"] + [f"Va_kappa{k:+g}" for k in KAPPAS]
                 + [f"Va_printed_kappa{k:+g}" for k in KAPPAS],
                 zip(alpha, *[data["pot"][k] for k in KAPPAS],
                     *[data["pot_printed"][k] for k in KAPPAS], strict=True))

    # -- energy flow
    fig, axs = figure(1, 2, 12, 4)
    ax = axs[0, 0]
    for k, col in ((FLOW_KAPPA, "tab:red"), (-FLOW_KAPPA, "tab:blue")):
        ax.plot(data["amps"], data["flow"][k], color=col, label=f"κ = {k:+g}")
    ax.axhline(0, color="k", lw=0.6)
    ax.set(xlabel="swing amplitude A [rad]", ylabel="averaged dH/dt [J/s]",
           title=f"averaged energy flow F(H), kθ = {K_THETA:g}")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    ax = axs[0, 1]
    for k, col in ((FLOW_KAPPA, "tab:red"), (-FLOW_KAPPA, "tab:blue")):
        r = data["sims"][k]
        s = plot_stride(len(r.t))
        H = tecs.energy_H(*columns(r)[1::2], pm)
        if r.metrics["caught_at"] is not None:
            keep = r.t <= r.metrics["caught_at"]
        else:
            keep = np.ones(len(r.t), bool)
        ax.plot(r.t[keep][::s], H[keep][::s], color=col, lw=0.6, alpha=0.6,
                label=f"simulated, κ = {k:+g}")
        p = data["preds"][k]
        ax.plot(p["t"], p["H"], color=col, lw=1.6, ls="--", label=f"averaged, κ = {k:+g}")
    ax.axhline(tecs.energy_H(np.pi - CATCH, 0.0, pm), color="tab:green", lw=0.8, ls=":",
               label="catch energy")
    ax.set_yscale("log")
    ax.set(xlabel="t [s]", ylabel="H (17) [J]", title="energy (17): simulation vs averaging")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.suptitle("Sec. 4: the energy-flow argument for the sign of κ", fontsize=10)
    tp, ts = f["predicted_catch_time"], f["simulated_catch_time"]
    caption = (
        "Left: period average of the first-order energy rate dH/dt ≈ −(J̄βκ/kθ) α'² cos α "
        "s'(α) over the free-pendulum orbit of amplitude A: negative for every amplitude with "
        "the printed κ = +1.15 (the law damps the swing) and positive with κ = −1.15 (it "
        "pumps). Right: the scalar averaged ODE dH/dt = F(H) (dashed) over the energy (17) of "
        "the simulated loop (paper-undamped preset, the analysis assumes no damping; TECS "
        "without balance, α(0) = 0.1 rad, 1 kHz, kθ = 49.5). Predicted time to the catch "
        f"energy {tp:.2f} s, simulated {ts:.2f} s; printed sign: predicted H "
        f"{f['printed_H_end_predicted']:.2e} J and simulated {f['printed_H_end_simulated']:.2e} "
        f"J after {T_FLOW - 1:g} s (from {f['H0']:.2e} J)." if tp and ts else
        "Energy flow: see the data file.")
    ctx.save_figure(fig, "sec4_energy_flow", "Sec. 4: energy flow and the sign of κ", caption,
                    "section4")
    ctx.save_csv("sec4_energy_flow", ["amplitude", "flow_printed", "flow_corrected"],
                 zip(data["amps"], data["flow"][FLOW_KAPPA], data["flow"][-FLOW_KAPPA],
                     strict=True))

    # -- zero sets
    fig, axs = figure(1, 3, 14, 4, sharey=True)
    A, D = np.meshgrid(data["za"], data["zd"])
    names = (("vbar", "TECS new input V̄m (22), κ = −1.5"),
             ("voltage", "TECS motor voltage V_m via (2)"),
             ("astrom", "Åström-Furuta pivot acceleration u"))
    for j, (key, title) in enumerate(names):
        ax = axs[0, j]
        g = data["grids"][key]
        ax.contourf(A, D, np.sign(g), levels=[-1.5, 0, 1.5], colors=["#c6dbef", "#fdd0a2"])
        ax.contour(A, D, g, levels=[0.0], colors="k", linewidths=1.0)
        if key == "astrom":  # the sign jump across alpha' = 0 and cos(alpha) = 0 is a zero too
            ax.axhline(0.0, color="k", lw=1.0)
            ax.axvline(np.pi / 2, color="k", lw=1.0)
            ax.axvline(-np.pi / 2, color="k", lw=1.0)
        ax.set(xlabel="α [rad]", title=title)
        ax.title.set_fontsize(9)
    axs[0, 0].set_ylabel("α' [rad/s]  (θ = θ' = 0)")
    fig.suptitle("Where the swing-up laws are zero (black lines; orange > 0, blue < 0)",
                 fontsize=10)
    z = f["zeros"]

    def zlist(name: str) -> str:
        return ", ".join(f"{v:+.2f}" for v in z[name]["along_alpha_at_alpha_dot_5"])

    caption = (
        "Zero sets at θ = θ' = 0 (paper-undamped model, kθ θ' = 0). The TECS input (22) "
        "vanishes wherever sin α cos α = 0, i.e. on the lines α = 0, ±π/2, ±π for every α' "
        f"(zeros along α at α' = 5 rad/s: {zlist('vbar')}"
        "), not only at α = π/2. The motor voltage that realises it through (2) vanishes at "
        "α = 0, ±π and on a curve where the linearizing terms cancel the swing term (at "
        f"α' = 5 rad/s: α = {zlist('voltage')}). "
        "The Åström-Furuta law sat(k(E − E_up) sign(α' cos α)) vanishes or changes sign on "
        "α' = 0, on α = ±π/2 and on the upright energy E = E_up (at α' = 5 rad/s: α = "
        f"{zlist('astrom')}, "
        "within the 0.035 rad grid).")
    ctx.save_figure(fig, "sec4_zero_sets", "Sec. 4: zero sets of the laws", caption,
                    "section4")
    rows = []
    for i, ad in enumerate(data["zd"][::4]):
        for j, a in enumerate(data["za"][::4]):
            rows.append((a, ad, data["grids"]["vbar"][4 * i, 4 * j],
                         data["grids"]["voltage"][4 * i, 4 * j],
                         data["grids"]["astrom"][4 * i, 4 * j]))
    ctx.save_csv("sec4_zero_sets", ["alpha", "alpha_dot", "tecs_vbar", "tecs_voltage",
                                    "astrom_accel"], rows)

r"""Figs. 6-8: kappa = 1.5, k_theta = 49.5 with the LQR balance controller.

The hybrid controller swings up with (25) and hands over to the LQR when
``|wrap(alpha - pi)| < 0.2`` (the paper prints the condition as ``alpha + pi < |0.2|``).
Fig. 8 shows the total energy rate error (21), computed here with
:func:`furuta.control.tecs.energy_rate_error` from the *true* pendulum acceleration of the plant
(:meth:`furuta.sim.result.Result.alpha_ddot`).

Eq. (23) says ``H̃e = 0``; that is exact only for the law (22), i.e. ``k_theta = 0``.  With the
arm term, the first line of (25) gives along the closed loop

    H̃e = alpha''/g + (beta/g) [1 + kappa Phi] sin(alpha) = (beta Lr / g^2) k_theta cos(alpha) theta'

(divide the first line of (25) by ``g``), which is not zero while the arm moves.  We plot
this prediction over the measured ``H̃e`` and quote the size of both against the size of the
desired rate ``H_e^d``.
"""

from __future__ import annotations

import numpy as np

from furuta.constants import CATCH
from furuta.control import tecs
from furuta.control.supervisor import MODE_SWING
from furuta.studies.reproduce.common import (
    HARDWARE,
    column_titles,
    columns,
    figure,
    mirror_to_positive,
    plot_stride,
    run,
    shade_modes,
    sign_corrected,
)

KAPPA, K_THETA = 1.5, 49.5
T_FINAL = 12.0


def runs(ctx) -> dict:
    return {s: run("tecs+lqr", preset=HARDWARE, plant=ctx.plant, t_final=T_FINAL, kappa=k,
                   k_theta=K_THETA, catch=CATCH)
            for s, k in (("printed", KAPPA), ("corrected", sign_corrected(KAPPA)))}


def predicted_error(theta_dot: np.ndarray, alpha: np.ndarray, k_theta: float, pm) -> np.ndarray:
    """``H̃e`` predicted by the first line of (25)
    (:func:`furuta.control.tecs.energy_rate_error_25`)."""
    return tecs.energy_rate_error_25(alpha, theta_dot, k_theta, pm)


def energy_rate_terms(r, kappa: float, pm) -> dict[str, np.ndarray]:
    """``H̃e`` (21) from the true alpha'' and its pieces, per sample of a run."""
    aldd = r.alpha_ddot()
    _, alpha, theta_dot, _ = columns(r)
    return {
        "error": tecs.energy_rate_error(alpha, aldd, kappa, pm),
        "rate": tecs.total_energy_rate(alpha, aldd, pm),
        "desired": tecs.desired_energy_rate(alpha, kappa, pm),
        "predicted": predicted_error(theta_dot, alpha, K_THETA, pm),
    }


def _rms(v: np.ndarray) -> float:
    return float(np.sqrt(np.mean(v * v))) if len(v) else float("nan")


def compute(ctx) -> dict:
    rs = runs(ctx)
    res = {k: ctx.simulate(r) for k, r in rs.items()}
    facts, energy = {}, {}
    for key, r in res.items():
        kappa = KAPPA if key == "printed" else sign_corrected(KAPPA)
        pm = ctx.model(rs[key].preset, dict(rs[key].changes))
        e = energy_rate_terms(r, kappa, pm)
        energy[key] = e
        swing = r.mode == MODE_SWING
        m = r.metrics
        x, _ = mirror_to_positive(r)
        facts[key] = {
            "kappa": kappa,
            "caught_at": m["caught_at"],
            "balanced": m["balanced"],
            "status": m["status"],
            "final_alpha": float(x[-1, 1]),
            "final_alpha_error": float(abs(np.cos(r.alpha[-1]) + 1.0)),
            "max_abs_theta": m["max_abs_theta"],
            "peak_voltage": m["peak_abs_voltage"],
            "rms_voltage": m["rms_voltage"],
            "swings": m["swings"],
            "rms_error_swing": _rms(e["error"][swing]),
            "rms_desired_swing": _rms(e["desired"][swing]),
            "rms_rate_swing": _rms(e["rate"][swing]),
            "rms_prediction_residual": _rms((e["error"] - e["predicted"])[swing]),
            "rms_error_last_s": _rms(e["error"][r.t >= T_FINAL - 1.0]),
        }
    return {"results": res, "energy": energy, "facts": facts}


def render(ctx, data) -> None:
    res, energy, facts = data["results"], data["energy"], data["facts"]
    titles = column_titles(KAPPA)
    keys = ("printed", "corrected")
    xs = {k: mirror_to_positive(res[k]) for k in keys}
    p, c = facts["printed"], facts["corrected"]
    mirror_note = (" Mirrored by the symmetry (θ, α, V) → −(θ, α, V) of eq. (1) so that upright "
                   "is at +π." if any(m for _, m in xs.values()) else "")
    setting = ("TECS law (25) with the LQR balance controller switching in at |α − π| < 0.2, "
               "qube-servo-2 preset (hardware-like), α(0) = 0.1 rad, ±10 V, 1 kHz, "
               f"{T_FINAL:g} s.")

    # Fig. 6: phase plane
    fig, axs = figure(1, 2, 11, 4.2)
    for j, key in enumerate(keys):
        r, (x, _) = res[key], xs[key]
        s = plot_stride(len(r.t))
        ax = axs[0, j]
        ax.plot(x[::s, 1], x[::s, 3], lw=0.5, color="tab:blue")
        ax.plot(x[-1, 1], x[-1, 3], "*", color="tab:green", ms=10, label="end")
        ax.axvline(np.pi, color="k", lw=0.6, ls="--")
        ax.axvspan(np.pi - CATCH, np.pi + CATCH, color="tab:green", alpha=0.12, lw=0)
        ax.set(xlabel="α [rad] (0 = down, upright at π)", ylabel="α' [rad/s]")
        ax.set_title(f"{titles[j]}, kθ = {K_THETA:g}", fontsize=9)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.suptitle("Fig. 6: κ = 1.5, kθ = 49.5 + LQR, phase plane", fontsize=10)
    caption = (f"{setting} Phase plane α–α' with upright at π, as in the paper. As printed "
               "(κ = +1.5) the oscillation decays and the pendulum never reaches the catch "
               "region. Sign-corrected (κ = −1.5) it swings up, is caught at "
               f"{c['caught_at']:.2f} s and converges to upright (final |cos α + 1| = "
               f"{c['final_alpha_error']:.1e}).{mirror_note}")
    ctx.save_figure(fig, "fig6_phase_plane", "Fig. 6: phase plane", caption, "fig6_8")
    ctx.save_runs_csv("fig6_phase_plane", res)

    # Fig. 7: theta and V_m
    fig, axs = figure(2, 2, 11, 6, sharex=True)
    for j, key in enumerate(keys):
        r, (x, _) = res[key], xs[key]
        sgn = -1.0 if xs[key][1] else 1.0
        s = plot_stride(len(r.t))
        ax = axs[0, j]
        ax.plot(r.t[::s], x[::s, 0], lw=0.8, color="tab:orange")
        ax.set(ylabel="θ [rad]")
        ax.set_title(f"{titles[j]}, kθ = {K_THETA:g}: max|θ| = "
                     f"{facts[key]['max_abs_theta']:.2f} rad", fontsize=9)
        ax = axs[1, j]
        ax.plot(r.t[::s], sgn * r.voltage[::s], lw=0.6, color="tab:purple")
        ax.set(xlabel="t [s]", ylabel="V_m [V]")
        for a in axs[:, j]:
            shade_modes(a, r.t, r.mode)
            a.grid(alpha=0.3)
    fig.suptitle("Fig. 7: κ = 1.5, kθ = 49.5 + LQR, arm angle θ and control input V_m",
                 fontsize=10)
    caption = (f"{setting} Green: balance controller active. Sign-corrected, the base stays "
               f"bounded (max|θ| = {c['max_abs_theta']:.2f} rad, well inside the ±135° cable "
               f"limit) with peak |V_m| = {c['peak_voltage']:.1f} V; as printed nothing "
               f"happens (max|θ| = {p['max_abs_theta']:.3f} rad).{mirror_note}")
    ctx.save_figure(fig, "fig7_theta_voltage", "Fig. 7: arm angle and control input", caption,
                    "fig6_8")
    ctx.save_runs_csv("fig7_theta_voltage", res)

    # Fig. 8: total energy rate error
    fig, axs = figure(1, 2, 11, 3.8)
    for j, key in enumerate(keys):
        r, e = res[key], energy[key]
        s = plot_stride(len(r.t))
        swing = r.mode == MODE_SWING
        pred = np.where(swing, e["predicted"], np.nan)  # (25) describes the swing-up only
        lim = 1.3 * max(float(np.max(np.abs(e["error"][swing]))), 1e-6)
        ax = axs[0, j]
        ax.plot(r.t[::s], e["error"][::s], lw=0.7, color="tab:blue",
                label="H̃e (21) from the true α''")
        ax.plot(r.t[::s], pred[::s], lw=0.7, ls="--", color="k",
                label="(βLr/g²) kθ cos α θ' from (25)")
        ax.set_ylim(-lim, lim)
        ax.plot(r.t[::s], -e["desired"][::s], lw=0.5, color="tab:red", alpha=0.6,
                label="−H_e^d (scale of the reference)")
        shade_modes(ax, r.t, r.mode)
        ax.set(xlabel="t [s]", ylabel="H̃e [1/m]")
        ax.set_title(f"{titles[j]}, kθ = {K_THETA:g}", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower left")
    fig.suptitle("Fig. 8: κ = 1.5, kθ = 49.5 + LQR, total energy rate error H̃e", fontsize=10)
    caption = (
        f"{setting} H̃e = α''/g + (1/Le)[1 + κΦ(α)] sin α (eq. 21) computed with "
        "tecs.energy_rate_error from the plant's true α''. Eq. (23) (H̃e = 0) holds only for "
        "kθ = 0: with kθ = 49.5, (25) gives H̃e = (βLr/g²) kθ cos α θ' (dashed), which the "
        f"simulation follows (rms residual {c['rms_prediction_residual']:.2g} against rms "
        f"H̃e {c['rms_error_swing']:.2g} 1/m during the corrected swing-up, where the desired "
        f"rate has rms {c['rms_desired_swing']:.2g} 1/m). H̃e is small only where θ' is, and "
        f"vanishes once balanced (rms {c['rms_error_last_s']:.1e} 1/m over the last second; "
        "the spike at the switch to the LQR is clipped).")
    ctx.save_figure(fig, "fig8_energy_rate_error", "Fig. 8: total energy rate error", caption,
                    "fig6_8")
    k = slice(None, None, 5)
    ctx.save_csv("fig8_energy_rate_error",
                 ["run", "t", "He_tilde", "He_tilde_predicted_25", "He", "He_desired", "mode"],
                 [(key, *row) for key in keys for row in zip(
                     res[key].t[k], energy[key]["error"][k], energy[key]["predicted"][k],
                     energy[key]["rate"][k], energy[key]["desired"][k], res[key].mode[k],
                     strict=True)])

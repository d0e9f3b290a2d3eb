"""Train a swing-up policy for the QUBE's sensors and a population of QUBEs; export it.

    pip install "furuta[rl]"           # stable-baselines3, sb3-contrib and PyTorch
    python examples/train_policy.py --algo sac --balance lqr --seed 0 --out results/pol-sac-0
    python examples/train_policy.py --evaluate results/pol-sac-0/policy.npz --study 200

Training runs on :class:`furuta.envs.history.HistoryVectorEnv`: lanes of
``furuta/SwingUp-v0`` at the robustness study's loop rates (``--loop-rates``, 500 Hz and
1 kHz) with its sensors (``--fidelity realistic``: 2048-count encoders, 50 rad/s velocity
filters at the loop rate), plants drawn at every episode from ``--randomize`` (the measured set
around ``qube-servo-3-identified`` and the QUBE-Servo 2 population around
``qube-servo-2-identified``), starts with alpha within +-0.3 rad as the study's; the policy acts
at ``--rate`` (100 Hz), its action held in between, and sees the observation ``--layout``
(``history-v1``: angles and finite-difference velocities of the last frames and its last
actions; ``filtered-v1``: the environments' own, with the filtered velocities).  With
``--balance lqr`` the LQR takes over within 0.2 rad of upright (the supervisor's
``policy+lqr``), and the policy only learns the swing-up.

Every ``--eval-every`` steps the deterministic policy runs ``--eval-episodes`` episodes of
held-out seeds (10 000 up, 10 s); the best evaluation's actor is kept.  At the end it is
written as a policy file (``OUT/policy.npz``, :mod:`furuta.control.policy`: numpy weights and
the training record) with ``OUT/summary.json``.  ``--study N`` then runs the exported file in
the robustness study (N held-out samples of the measured set, seed 1, ``--plants``) as the
registered controller ``policy`` or ``policy+lqr`` with that file, inside the supervisor
(:func:`furuta.studies.robustness.policy.run_policy`): the code that runs it everywhere.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

import numpy as np

import furuta
from furuta.control.policy import PolicyController, save_policy
from furuta.envs.history import HistoryVectorEnv
from furuta.studies.robustness.policy import run_policy
from furuta.studies.robustness.study import study_sensors, summarize, uncertainty_set

EVAL_SEED = 10_000
ROBUSTNESS_SEED = 1
INIT = ((-0.05, -0.3, -0.05, -0.05), (0.05, 0.3, 0.05, 0.05))
#: the uncertainty sets and the preset each is centred on (the study's centre for "measured")
CENTRES = {"measured": "qube-servo-3-identified", "population": "qube-servo-2-identified",
           "v1": "qube-servo-2", "none": "qube-servo-3-identified"}


def lqr_gain() -> tuple:
    """The project's balance LQR on the nominal model (what ``policy+lqr`` runs)."""
    return furuta.build_controller("lqr", furuta.Params()).balance.K


def make_env(args, n: int, t_final: float) -> HistoryVectorEnv:
    """``n`` lanes spread over every (uncertainty set, loop rate) pair."""
    pairs = [(s, r) for s in args.randomize for r in args.loop_rates]
    groups = []
    for i, (name, rate) in enumerate(pairs):
        k = n // len(pairs) + (1 if i < n % len(pairs) else 0)
        if k:
            groups.append((k, {"fidelity": args.fidelity, "reward": args.reward,
                               "randomize": False if name == "none" else name,
                               "preset": CENTRES[name], "rate": float(rate), "init": INIT,
                               "t_final": t_final}))
    return HistoryVectorEnv(groups, rate=args.rate, layout=args.layout, balance=args.balance,
                            lqr_gain=lqr_gain())


def evaluate(predict, args, episodes: int) -> dict:
    """Success (the episode's metrics say ``balanced``) of the first episode of ``episodes``
    lanes seeded from :data:`EVAL_SEED`, 10 s each."""
    env = make_env(args, episodes, 10.0)
    obs, _ = env.reset(seed=EVAL_SEED)
    live = np.ones(episodes, dtype=bool)
    met = [None] * episodes
    while live.any():
        obs, _, te, tr, info = env.step(predict(obs))
        for i in np.flatnonzero((te | tr) & live):
            met[i] = info["metrics"][i]
            live[i] = False
    ok = [bool(m["balanced"]) for m in met]
    caught = [m["caught_at"] for m in met if m["caught_at"] is not None]
    return {"episodes": episodes, "success": float(np.mean(ok)), "caught": len(caught),
            "median_caught_at_s": float(np.median(caught)) if caught else None}


def study(path, balance: str, n: int, plants, label: str) -> list:
    """The policy file's rows in the robustness study (measured set, seed 1): the registered
    controller ``policy`` (or ``policy+lqr`` for a file made for the LQR catch) with this file,
    inside the supervisor, as ``furuta robustness --controller policy+lqr`` runs it."""
    sample, centre, _ = uncertainty_set("measured")
    samples = sample(n, ROBUSTNESS_SEED)
    name = "policy+lqr" if balance == "lqr" else "policy"
    pm = furuta.controller_model(furuta.plant_array(centre))
    ctrl = furuta.build_controller(name, pm, options={"path": str(path)})
    rows = []
    for kind in plants:
        met = run_policy(ctrl, samples, kind, study_sensors())
        rows.append({"label": label, "controller": name, "plant": kind, **summarize(met)})
        print(f"  {kind:5s} {label}: {rows[-1]['success_rate']:.1%}", file=sys.stderr,
              flush=True)
    return rows


def study_record(rows: list) -> dict:
    """The study's success per plant, as a policy file keeps it."""
    return {"uncertainty": "measured", "seed": ROBUSTNESS_SEED, "sensors": "realistic",
            "loop_rates": [500.0, 1000.0],
            "plants": {r["plant"]: {"n": r["n"], "success_rate": r["success_rate"],
                                    "ci95": r["ci95"],
                                    "swing_up_time_median": r["swing_up_time"].get("median")
                                    if isinstance(r["swing_up_time"], dict) else None}
                       for r in rows}}


def train(args) -> int:
    try:
        import torch  # noqa: PLC0415  (the optional [rl] extra, only for training)
        from sb3_contrib import TQC  # noqa: PLC0415  (idem)
        from stable_baselines3 import SAC  # noqa: PLC0415  (idem)
        from stable_baselines3.common.callbacks import BaseCallback  # noqa: PLC0415  (idem)

        from furuta.envs.sb3_policy import HistorySB3VecEnv, actor_layers  # noqa: PLC0415  (idem)
    except ImportError as exc:
        raise SystemExit(f"training needs the rl extra: pip install 'furuta[rl]' ({exc})"
                         ) from None
    torch.set_num_threads(args.threads)

    env = HistorySB3VecEnv(make_env(args, args.envs, args.t_final), args.seed)
    net = list(args.net)
    algo = SAC if args.algo == "sac" else TQC
    model = algo("MlpPolicy", env, learning_rate=args.lr, buffer_size=args.steps,
                 learning_starts=args.learning_starts, batch_size=args.batch_size,
                 gamma=args.gamma, tau=0.005, train_freq=1,
                 gradient_steps=max(1, round(args.gradient_steps * args.envs)),
                 policy_kwargs={"net_arch": net}, seed=args.seed, device="cpu", verbose=0)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    def predict(obs):
        return model.predict(obs, deterministic=True)[0]

    class Progress(BaseCallback):
        def __init__(self):
            super().__init__()
            self.history, self.best, self.best_layers = [], -1.0, None
            self.next, self.t0 = args.eval_every, time.perf_counter()

        def _on_step(self) -> bool:
            if self.num_timesteps < self.next:
                return True
            self.next += args.eval_every
            row = {"steps": int(self.num_timesteps),
                   "wall_s": round(time.perf_counter() - self.t0, 1),
                   **evaluate(predict, args, args.eval_episodes)}
            self.history.append(row)
            print(f"  {row['steps']:>8} steps {row['wall_s']:>7.1f} s  success "
                  f"{row['success']:.3f}  caught {row['caught']}/{row['episodes']}", flush=True)
            if row["success"] >= self.best:  # ties keep the later (trained longer)
                self.best, self.best_layers = row["success"], actor_layers(self.model)
                self.best_steps = row["steps"]
            return not (args.stop_at is not None and row["success"] >= args.stop_at)

    prog = Progress()
    print(f"{args.algo} {args.layout} balance={args.balance} seed {args.seed}: {args.steps} "
          f"steps, {args.envs} lanes", flush=True)
    t0 = time.perf_counter()
    model.learn(args.steps, callback=prog)
    wall = time.perf_counter() - t0
    final = evaluate(predict, args, args.eval_episodes)
    layers, best_steps = prog.best_layers, getattr(prog, "best_steps", None)
    if layers is None or final["success"] >= prog.best:
        layers, best_steps = actor_layers(model), int(model.num_timesteps)
    model.save(out / "model.zip")
    record = {
        "command": "python examples/train_policy.py " + shlex.join(sys.argv[1:]),
        "algorithm": {"sac": "SAC", "tqc": "TQC (sb3-contrib)"}[args.algo],
        "seed": args.seed, "reward": args.reward, "randomize": list(args.randomize),
        "loop_rates": list(args.loop_rates), "fidelity": args.fidelity,
        "env_steps": int(model.num_timesteps), "exported_at_steps": best_steps,
        "train_wall_s": round(wall, 1), "net": net, "gamma": args.gamma, "lr": args.lr,
        "eval": {"seeds_from": EVAL_SEED, "best": prog.best, "final": final},
        "history": prog.history,
    }
    opts = dict(layout=args.layout, rate=args.rate, v_max=env.env.v_max,
                sensors=env.env.groups[0].base.config.sensors, balance=args.balance,
                obs_high=env.env.obs_high.tolist() if args.layout == "filtered-v1" else None)
    save_policy(out / "policy.npz", layers, **opts, record=record)
    if args.check_torch:
        check_export(model, out / "policy.npz", env.env.single_observation_space)
    summary = dict(record)
    print(json.dumps({k: v for k, v in summary.items() if k != "history"}, indent=1))
    if args.study:
        t1 = time.perf_counter()
        rows = study(out / "policy.npz", args.balance, args.study, args.plants,
                     f"{args.algo} seed {args.seed}")
        summary["study"] = rows
        summary["study_wall_s"] = round(time.perf_counter() - t1, 1)
        record["study"] = study_record(rows)  # the success measured, kept in the file
        save_policy(out / "policy.npz", layers, **opts, record=record)
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(f"wrote {out / 'policy.npz'} and {out / 'summary.json'}")
    return 0


def check_export(model, path, space) -> None:
    """The exported file's forward pass against the model's deterministic prediction (only
    meaningful when the exported actor is the final one)."""
    ctrl = PolicyController(path)
    obs = np.random.default_rng(0).uniform(space.low, space.high, (64, space.shape[0]))
    ref = model.predict(obs.astype(np.float32), deterministic=True)[0][:, 0]
    got = np.array([ctrl.action(o.astype(np.float32)) for o in obs])
    print(f"export check: max |numpy - torch| = {np.max(np.abs(got - ref)):.2e}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--algo", choices=["sac", "tqc"], default="sac")
    ap.add_argument("--layout", choices=["history-v1", "filtered-v1"], default="history-v1")
    ap.add_argument("--balance", choices=["none", "lqr"], default="lqr")
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--envs", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--randomize", nargs="+", default=["measured", "population"],
                    choices=sorted(CENTRES), help="uncertainty sets (none: the nominal plant)")
    ap.add_argument("--fidelity", default="realistic")
    ap.add_argument("--loop-rates", type=float, nargs="+", default=[500.0, 1000.0])
    ap.add_argument("--rate", type=float, default=100.0, help="the policy's rate [Hz]")
    ap.add_argument("--t-final", type=float, default=6.0, help="training episode length [s]")
    ap.add_argument("--reward", default="exp-quadratic")
    ap.add_argument("--net", type=int, nargs="+", default=[64, 64])
    ap.add_argument("--gradient-steps", type=float, default=0.25)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--gamma", type=float, default=0.99)
    ap.add_argument("--learning-starts", type=int, default=5_000)
    ap.add_argument("--batch-size", type=int, default=256)
    ap.add_argument("--eval-every", type=int, default=25_000)
    ap.add_argument("--eval-episodes", type=int, default=64)
    ap.add_argument("--stop-at", type=float, default=None,
                    help="stop at the first evaluation with this success")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--check-torch", action="store_true")
    ap.add_argument("--out", default="results/policy")
    ap.add_argument("--study", type=int, default=0, metavar="N",
                    help="run the exported policy in the robustness study on N samples")
    ap.add_argument("--plants", nargs="+", default=["paper"], choices=["paper", "rigid"])
    ap.add_argument("--evaluate", metavar="FILE", help="only run FILE in the study (--study N)")
    ap.add_argument("--write-record", action="store_true",
                    help="with --evaluate: keep the study's success in the file's record")
    args = ap.parse_args(argv)
    if args.evaluate:
        from furuta.control.policy import load_policy  # noqa: PLC0415  (evaluation only)

        pol = load_policy(args.evaluate)
        rows = study(args.evaluate, pol.balance, args.study or 200, args.plants,
                     Path(args.evaluate).parent.name)
        print(json.dumps(rows, indent=1))
        if args.write_record:  # the success measured, kept in the file
            save_policy(args.evaluate, pol.layers, layout=pol.layout, rate=pol.rate,
                        v_max=pol.v_max, sensors=pol.sensors, balance=pol.balance,
                        obs_high=pol.obs_high,
                        record={**pol.record, "study": study_record(rows)})
        return 0
    return train(args)


if __name__ == "__main__":
    raise SystemExit(main())

"""Train stable-baselines3's SAC to swing up and balance the QUBE, then measure its success.

    pip install "furuta[rl]"           # stable-baselines3 and PyTorch
    python examples/train_sac.py --stop-at-target --out results/sac
    python examples/train_sac.py --randomize --fidelity realistic --out results/sac-dr
    python examples/train_sac.py --model results/sac/model.zip --episodes 0 --robustness 200

Training runs on ``furuta/SwingUp-v0`` (100 Hz, ±10 V, 10 s episodes, the ``exp-quadratic``
reward by default: docs/learning.md says why) through the vector adapter
``furuta.envs.sb3.FurutaSB3VecEnv``: ``--envs`` lanes in one compiled call per step,
``--gradient-steps`` gradient steps per environment step (default 0.25: 2 per step of the 8
lanes), 64x64 networks.  ``--randomize`` trains on a new plant from the robustness study's
uncertainty set at every episode, ``--fidelity realistic`` on the QUBE's sensors.

The deterministic policy is then evaluated on ``--episodes`` seeded episodes (seeds 10 000 and
up, never used in training) of the nominal plant and as many of the randomized one.  An episode
succeeds when the run's metrics say ``balanced``: within 0.05 rad of upright for the whole last
second.  Printed, and written to ``OUT/summary.json`` with the model in ``OUT/model.zip``: the
environment steps, the wall time of training, the success rates, and the same evaluation (20
episodes of each plant) at each ``--eval-every`` steps during training, the model then saved
to ``OUT/checkpoint.zip`` and the best one so far to ``OUT/best.zip``.  The first evaluation
reaching ``--target`` success tells how many steps the swing-up took to learn;
``--stop-at-target`` ends training there.

``--robustness N`` runs the policy in the robustness study as a Python-engine controller
(:mod:`furuta.studies.robustness.policy`, held for 10 ms as in training) on N samples of each
``--uncertainty`` set, seed ``--robustness-seed`` (1: the held-out sample of ``furuta tune``),
next to the study's compiled controllers on the same samples: ``OUT/robustness.md`` and
``OUT/robustness.json``.  ``--model PATH`` evaluates a saved model instead of training one
(``OUT/evaluation.json``, OUT defaulting to the model's folder).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import furuta.envs  # noqa: F401  (registers the environments)

try:
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback
except ImportError as exc:  # the optional [rl] extra
    raise SystemExit(f"this example needs stable-baselines3: pip install 'furuta[rl]' ({exc})"
                     ) from None

from furuta.envs.config import make_config
from furuta.envs.sb3 import FurutaSB3VecEnv
from furuta.studies.robustness.policy import policy_study
from furuta.studies.robustness.report import markdown_table
from furuta.studies.robustness.study import run_study

EVAL_SEED = 10_000
#: the held-out sample of the robustness study (``furuta tune`` re-measures its gains on it)
ROBUSTNESS_SEED = 1


def evaluate(model, episodes: int, randomize: bool, fidelity: str, reward: str) -> dict:
    """Success rate of the deterministic policy over ``episodes`` seeded episodes, run as the
    lanes of one vector environment (the first episode of each lane counts)."""
    envs = gym.make_vec("furuta/SwingUp-v0", num_envs=episodes, randomize=randomize,
                        fidelity=fidelity, reward=reward)
    obs, _ = envs.reset(seed=EVAL_SEED)
    live = np.ones(episodes, dtype=bool)
    metrics = [None] * episodes
    returns = np.zeros(episodes)
    while live.any():
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, term, trunc, info = envs.step(action)
        returns += np.where(live, reward, 0.0)
        for i in np.flatnonzero((term | trunc) & live):
            metrics[i] = info["metrics"][i]
            live[i] = False
    balanced = [bool(m["balanced"]) for m in metrics]
    caught = [m["caught_at"] for m in metrics if m["caught_at"] is not None]
    return {"episodes": episodes, "success": float(np.mean(balanced)),
            "caught": len(caught), "median_caught_at_s": float(np.median(caught)) if caught
            else None, "mean_return": float(returns.mean())}


class Progress(BaseCallback):
    """Evaluate on the nominal and the randomized plant every ``every`` environment steps; save
    the model then to ``checkpoint`` (if given; the best so far, by the sum of the two
    success rates, beside it as ``best.zip``), and stop at ``target`` success if ``stop``
    (on both plants if ``both``)."""

    def __init__(self, every: int, episodes: int, fidelity: str, reward: str,
                 checkpoint: Path | None = None, target: float = 1.1, stop: bool = False,
                 both: bool = False):
        super().__init__()
        self.both = both
        self.every, self.episodes, self.fidelity, self.reward = every, episodes, fidelity, reward
        self.checkpoint, self.target, self.stop = checkpoint, target, stop
        self.history: list[dict] = []
        self.t0 = time.perf_counter()
        self._next = every
        self._best = -1.0

    def _on_step(self) -> bool:
        if not self.every or self.num_timesteps < self._next:
            return True
        self._next += self.every
        row = {"steps": self.num_timesteps,
               "wall_s": round(time.perf_counter() - self.t0, 1),
               **evaluate(self.model, self.episodes, False, self.fidelity, self.reward),
               "randomized_success": evaluate(self.model, self.episodes, True, self.fidelity,
                                              self.reward)["success"]}
        self.history.append(row)
        print(f"  {row['steps']:>8} steps  {row['wall_s']:>7.1f} s  success "
              f"{row['success']:.2f} (randomized {row['randomized_success']:.2f})  caught "
              f"{row['caught']}/{row['episodes']}  return {row['mean_return']:.1f}", flush=True)
        if self.checkpoint is not None:
            self.model.save(self.checkpoint)
            score = row["success"] + row["randomized_success"]
            if score > self._best:  # the best evaluation so far: OUT/best.zip
                self._best = score
                self.model.save(self.checkpoint.with_name("best.zip"))
        reached = row["success"] >= self.target and (
            not self.both or row["randomized_success"] >= self.target)
        return not (self.stop and reached)


class SACPolicy:
    """The deterministic policy of a trained SAC model as a Python-engine controller
    ``f(t, y) -> volts`` of the measurement ``y = [theta, alpha, theta', alpha']``: the
    environment's observation of ``y`` (``[cos theta, sin theta, cos alpha, sin alpha, theta',
    alpha']``, velocities clipped to the observation bounds), the actor's mean action squashed
    by tanh (what ``model.predict(obs, deterministic=True)`` returns), times ``v_max``.  The
    actor's weights are copied into numpy, a call takes microseconds; the copy is checked
    against ``model.predict`` on random observations.  ``rate`` is the control rate the policy
    was trained at (100 Hz): the study holds its action for ``loop rate / rate`` samples."""

    def __init__(self, model, **env_options):
        cfg = make_config(**env_options)
        self.v_max, self.rate = float(cfg.v_max), float(cfg.rate)
        self.high = cfg.observation_high().astype(np.float64)
        actor = model.actor
        linear = [m for m in actor.latent_pi if hasattr(m, "weight")] + [actor.mu]
        self.layers = [(m.weight.detach().cpu().numpy().astype(np.float32),
                        m.bias.detach().cpu().numpy().astype(np.float32)) for m in linear]
        rng = np.random.default_rng(0)
        obs = (rng.uniform(-1.0, 1.0, (64, 6)) * self.high).astype(np.float32)
        ref, _ = model.predict(obs, deterministic=True)
        got = np.array([self.action(o) for o in obs])
        if not np.allclose(got, ref[:, 0], atol=1e-5):
            raise RuntimeError("the numpy copy of the SAC actor disagrees with model.predict")

    def action(self, obs: np.ndarray) -> float:
        h = obs
        for w, b in self.layers[:-1]:
            h = np.maximum(w @ h + b, 0.0)
        w, b = self.layers[-1]
        return float(np.tanh(w @ h + b)[0])

    def __call__(self, t: float, y: np.ndarray) -> float:
        obs = np.array([np.cos(y[0]), np.sin(y[0]), np.cos(y[1]), np.sin(y[1]), y[2], y[3]])
        obs = np.clip(obs, -self.high, self.high).astype(np.float32)
        return self.action(obs) * self.v_max


def robustness(model, n: int, seed: int, sets: list[str], plants: list[str], fidelity: str,
               label: str = "SAC (100 Hz, Python engine)") -> dict:
    """The policy's rows in the robustness study (``furuta robustness --samples n --seed seed
    --uncertainty SET``) next to the study's compiled controllers on the same samples."""
    policy = SACPolicy(model, fidelity=fidelity)
    out = {}
    for name in sets:
        study = run_study(n, seed, plants, progress=True, uncertainty=name)
        rows = list(study.results)
        t0 = time.perf_counter()
        sac, _ = policy_study(policy, label, n_samples=n, seed=seed, uncertainty=name,
                              plants=plants, control_rate=policy.rate)
        out[name] = {"settings": study.settings, "policy_wall_s": round(
            time.perf_counter() - t0, 1), "rows": rows + sac}
    return out


def robustness_markdown(result: dict) -> str:
    """The study's table per uncertainty set."""
    parts = []
    for name, r in result.items():
        s = r["settings"]
        parts.append(f"## Uncertainty set `{name}`: N = {s['n_samples']} (seed {s['seed']}), "
                     f"{s['t_final']:g} s runs\n\n" + markdown_table(r["rows"]))
    return "\n".join(parts)


def write_robustness(result: dict, out: Path | None) -> None:
    text = robustness_markdown(result)
    print(text)
    if out is not None:
        (out / "robustness.json").write_text(json.dumps(result, indent=1) + "\n")
        (out / "robustness.md").write_text("# SAC in the robustness study\n\n" + text)
        print(f"wrote {out / 'robustness.json'} and {out / 'robustness.md'}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=300_000, help="environment steps of training")
    ap.add_argument("--envs", type=int, default=8, help="lanes collecting in parallel")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--randomize", action="store_true", help="train on randomized plants")
    ap.add_argument("--fidelity", default="ideal", help="ideal, realistic or qube-python")
    ap.add_argument("--episodes", type=int, default=100, help="evaluation episodes per plant")
    ap.add_argument("--eval-every", type=int, default=25_000,
                    help="evaluate during training every N steps (0: never)")
    ap.add_argument("--target", type=float, default=0.9, help="success rate that counts as "
                    "learned")
    ap.add_argument("--net", type=int, nargs="+", default=[64, 64],
                    help="hidden layers of the actor and the critics (default 64 64)")
    ap.add_argument("--gradient-steps", type=float, default=0.25,
                    help="gradient steps per environment step (default 0.25)")
    ap.add_argument("--reward", default="exp-quadratic",
                    help="the environment's reward: exp-quadratic (default), height, gym-brt")
    ap.add_argument("--gamma", type=float, default=0.99, help="discount per control step")
    ap.add_argument("--learning-starts", type=int, default=5_000,
                    help="random-action steps before the first gradient step")
    ap.add_argument("--batch-size", type=int, default=256)
    ap.add_argument("--lr", type=float, default=1e-3, help="learning rate (default 1e-3)")
    ap.add_argument("--stop-at-target", action="store_true",
                    help="end training at the first evaluation reaching --target (with "
                         "--randomize: on the nominal and the randomized plant)")
    ap.add_argument("--threads", type=int, default=1, help="PyTorch threads (default 1)")
    ap.add_argument("--model", help="evaluate this saved model (model.zip) instead of training: "
                    "--episodes and --robustness, written to OUT/evaluation.json")
    ap.add_argument("--robustness", type=int, default=0, metavar="N",
                    help="also run the policy in the robustness study on N samples per set "
                         "(0: no)")
    ap.add_argument("--robustness-seed", type=int, default=ROBUSTNESS_SEED,
                    help=f"seed of the study's samples (default {ROBUSTNESS_SEED}, held out)")
    ap.add_argument("--uncertainty", nargs="+", default=["v1", "measured"],
                    choices=["v1", "measured"], help="uncertainty sets of the study")
    ap.add_argument("--plants", nargs="+", default=["paper", "rigid"],
                    choices=["paper", "rigid"], help="plant structures of the study")
    ap.add_argument("--out", help="folder for model.zip and summary.json")
    args = ap.parse_args(argv)
    for name, ok in (("--steps", args.steps >= 1), ("--envs", args.envs >= 1),
                     ("--episodes", args.episodes >= 0), ("--robustness", args.robustness >= 0),
                     ("--gradient-steps", args.gradient_steps > 0),
                     ("--eval-every", args.eval_every >= 0), ("--threads", args.threads >= 1)):
        if not ok:
            ap.error(f"{name} is out of range: {getattr(args, name[2:].replace('-', '_'))}")
    if args.model is not None and not Path(args.model).is_file():
        ap.error(f"--model {args.model}: no such file")
    if args.model is not None and args.out is None:
        args.out = str(Path(args.model).parent)

    import torch  # noqa: PLC0415  (stable-baselines3 has imported it already)

    torch.set_num_threads(args.threads)
    if args.model is not None:
        return evaluate_saved(args)
    env = FurutaSB3VecEnv("furuta/SwingUp-v0", num_envs=args.envs, seed=args.seed,
                          randomize=args.randomize, fidelity=args.fidelity, reward=args.reward)
    model = SAC("MlpPolicy", env, learning_rate=args.lr, buffer_size=args.steps,
                learning_starts=args.learning_starts, batch_size=args.batch_size,
                gamma=args.gamma, tau=0.005, train_freq=1,
                gradient_steps=max(1, round(args.gradient_steps * args.envs)),
                policy_kwargs={"net_arch": list(args.net)},
                seed=args.seed, device="cpu", verbose=0)
    out = Path(args.out) if args.out else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    progress = Progress(args.eval_every, min(args.episodes, 20), args.fidelity, args.reward,
                        checkpoint=out / "checkpoint.zip" if out is not None else None,
                        target=args.target, stop=args.stop_at_target, both=args.randomize)
    print(f"SAC on furuta/SwingUp-v0 ({'randomized' if args.randomize else 'nominal'} plant, "
          f"{args.fidelity}, {args.reward} reward), {args.steps} steps, {args.envs} lanes",
          flush=True)
    t0 = time.perf_counter()
    model.learn(args.steps, callback=progress)
    wall = time.perf_counter() - t0
    learned = next((r["steps"] for r in progress.history if r["success"] >= args.target), None)
    summary = {
        "env": "furuta/SwingUp-v0", "algorithm": "SAC (stable-baselines3)",
        "train_steps": int(model.num_timesteps), "train_wall_s": round(wall, 1),
        "lanes": args.envs, "seed": args.seed, "randomized_training": args.randomize,
        "net": list(args.net), "gradient_steps_per_env_step": args.gradient_steps,
        "fidelity": args.fidelity, "reward": args.reward, "gamma": args.gamma,
        "learning_starts": args.learning_starts, "batch_size": args.batch_size, "lr": args.lr,
        "nominal": evaluate(model, args.episodes, False, args.fidelity, args.reward),
        "randomized": evaluate(model, args.episodes, True, args.fidelity, args.reward),
        "learned_at_steps": learned, "learned_randomized_at_steps": next(
            (r["steps"] for r in progress.history if r["randomized_success"] >= args.target),
            None),
        "target": args.target, "history": progress.history,
    }
    print(json.dumps({k: v for k, v in summary.items() if k != "history"}, indent=2))
    if out is not None:  # saved before the robustness runs, which take minutes
        model.save(out / "model.zip")
        (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        print(f"wrote {out / 'model.zip'} and {out / 'summary.json'}")
    if args.robustness:
        summary["robustness"] = run_robustness(model, args, out)
        if out is not None:
            (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return 0


def run_robustness(model, args, out: Path | None) -> dict:
    """``--robustness``: run, print and write the study; the policy's rows as plain data."""
    rob = robustness(model, args.robustness, args.robustness_seed, args.uncertainty,
                     args.plants, args.fidelity)
    write_robustness(rob, out)
    return {k: {"settings": v["settings"], "policy_wall_s": v["policy_wall_s"],
                "rows": [r for r in v["rows"] if r["controller"] == "python"]}
            for k, v in rob.items()}


def evaluate_saved(args) -> int:
    """``--model``: the success over ``--episodes`` and the robustness rows of a saved model."""
    model = SAC.load(args.model, device="cpu")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ev: dict = {"model": str(args.model), "fidelity": args.fidelity, "reward": args.reward}
    if args.episodes > 0:
        ev["nominal"] = evaluate(model, args.episodes, False, args.fidelity, args.reward)
        ev["randomized"] = evaluate(model, args.episodes, True, args.fidelity, args.reward)
        print(json.dumps(ev, indent=2), flush=True)
    if args.robustness:
        ev["robustness"] = run_robustness(model, args, out)
    (out / "evaluation.json").write_text(json.dumps(ev, indent=2) + "\n")
    print(f"wrote {out / 'evaluation.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

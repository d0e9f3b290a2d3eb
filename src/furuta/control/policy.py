"""A learned swing-up as a controller: a small network's forward pass in numpy, its file.

A policy file (``.npz``) holds the deterministic actor of a trained agent as plain arrays
(``W0, b0, W1, b1, ...``: ``h = relu(W h + b)`` through the hidden layers, then
``a = tanh(W h + b)``, the mean action squashed as SAC's and TQC's actors squash it) and one
JSON string ``meta`` that says how it was made and how it must be run: the observation layout
and its version, the control rate, the sensors it was trained on, the action scale ``v_max``,
whether it was trained to hand over to the LQR (``balance``), and the record of its training
(command, algorithm, seed, reward, randomization, environment steps, wall time, success).
:func:`load_policy` refuses a file whose layout is not one this module builds
(:class:`PolicyFileError`, one line).

The observation is built by one function, :func:`observe`, used both by
:class:`PolicyController` at run time and by the training wrapper
(:mod:`furuta.envs.history`), so training and running see the same numbers.  Two layouts:

``history-v1`` (10 numbers)
    ``cos theta, sin theta, cos alpha, sin alpha`` of the newest measured angles, the
    velocities of the last two control periods by finite differences of the measured angles at
    the policy's own rate (``(theta_k - theta_{k-1}) rate``, the same for ``wrap(alpha_k -
    alpha_{k-1})``), divided by :data:`VEL_SCALE` and clipped to +-:data:`VEL_CLIP`, and the
    policy's last two actions (in [-1, 1]).  It reads no filtered velocity, so the QUBE's
    velocity filters, and the rate they run at, do not enter it.
``filtered-v1`` (6 numbers)
    the environments' own observation: ``cos theta, sin theta, cos alpha, sin alpha`` and the
    measured (filtered) velocities clipped to ``obs_high`` (``furuta.envs`` docs).

At the first call after :meth:`PolicyController.reset` the history holds that measurement
only: both velocities are 0, both past actions 0 (the training wrapper starts its episodes the
same way).  This module needs numpy and the plant's compiled sine (the environments' own): no
torch, Gymnasium or stable-baselines3.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, is_dataclass
from pathlib import Path

import numpy as np

from furuta._io import atomic_write
from furuta.plant.dynamics import sincos_array
from furuta.plant.dynamics import wrap as _wrap_compiled

#: the angle wrap of the compiled code, its numpy body (no compilation for a Python call)
wrap = _wrap_compiled.py_func

#: the policy file format this module reads and writes
FORMAT = "furuta-policy"
FORMAT_VERSION = 1
#: velocity scale [rad/s] and clip (in scaled units) of the ``history-v1`` observation
VEL_SCALE = 10.0
VEL_CLIP = 10.0
#: observation layouts: name -> (length, frames of measured angles kept, past actions kept)
LAYOUTS = {"history-v1": (10, 3, 2), "filtered-v1": (6, 1, 0)}
#: the fields of a sensor chain (``furuta.Sensors``, sim/sensors.py: this layer reads them by
#: name and does not import it)
SENSOR_FIELDS = ("counts", "filter", "wc_theta", "wc_alpha", "delay", "noise_theta",
                 "noise_alpha", "jitter")
#: the sensor fields each layout depends on (a run with other values is refused)
LAYOUT_SENSORS = {
    "history-v1": ("counts", "delay", "noise_theta", "noise_alpha", "jitter"),
    "filtered-v1": SENSOR_FIELDS,
}
#: the shipped policies (package data): one that swings up and balances by itself (the
#: default of :class:`PolicyController`, for ``policy``), and one trained to hand over to the
#: LQR within 0.2 rad of upright (``balance = "lqr"``, for ``policy+lqr``)
POLICIES = Path(__file__).resolve().parent.parent / "data" / "policies"
SHIPPED = POLICIES / "swingup.npz"
SHIPPED_LQR = POLICIES / "swingup-lqr.npz"


class PolicyFileError(ValueError):
    """A policy file that cannot be used (the message names the problem)."""


def observe(layout: str, angles: np.ndarray, actions: np.ndarray, rate: float,
            measured: np.ndarray | None = None, obs_high: np.ndarray | None = None
            ) -> np.ndarray:
    """The observation of ``layout`` as float32, for one lane or a batch.

    ``angles``: ``(..., frames, 2)`` measured ``[theta, alpha]``, newest first (``frames`` of
    :data:`LAYOUTS`); ``actions``: ``(..., n_actions)`` the past actions in [-1, 1], newest
    first; ``rate``: the control rate [Hz]; for ``filtered-v1`` ``measured`` (``(..., 4)``, the
    whole measurement) and ``obs_high`` (the bounds of its 6 numbers)."""
    angles = np.asarray(angles, dtype=np.float64)
    s_th, c_th = _sincos(angles[..., 0, 0])
    s_al, c_al = _sincos(angles[..., 0, 1])
    head = [c_th, s_th, c_al, s_al]
    if layout == "history-v1":
        vel = []
        for k in range(LAYOUTS[layout][1] - 1):
            d_th = (angles[..., k, 0] - angles[..., k + 1, 0]) * rate
            d_al = wrap(angles[..., k, 1] - angles[..., k + 1, 1]) * rate
            vel += [d_th / VEL_SCALE, d_al / VEL_SCALE]
        vel = np.clip(np.stack(vel, axis=-1), -VEL_CLIP, VEL_CLIP)
        acts = np.asarray(actions, dtype=np.float64)
        obs = np.concatenate([np.stack(head, axis=-1), vel, acts], axis=-1)
    elif layout == "filtered-v1":
        m = np.asarray(measured, dtype=np.float64)
        obs = np.stack(head + [m[..., 2], m[..., 3]], axis=-1)
        high = np.asarray(obs_high, dtype=np.float64)
        obs = np.clip(obs, -high, high)
    else:
        raise PolicyFileError(f"unknown observation layout {layout!r}; this version builds "
                              f"{', '.join(LAYOUTS)}")
    return obs.astype(np.float32)


def _sincos(x) -> tuple[np.ndarray, np.ndarray]:
    """``(sin x, cos x)`` of the compiled code (:func:`furuta.plant.dynamics.sincos`, what the
    environments' observation uses), in the shape of ``x``."""
    a = np.asarray(x, dtype=np.float64)
    s, c = sincos_array(np.ascontiguousarray(a).ravel())
    return s.reshape(a.shape), c.reshape(a.shape)


class History:
    """The measured angles and past actions an observation needs, for ``shape`` lanes (``()``
    for one): :meth:`start` at an episode's first measurement, :meth:`push` at every later
    one, :meth:`act` with the action taken."""

    def __init__(self, layout: str, shape: tuple[int, ...] = ()):
        if layout not in LAYOUTS:
            raise PolicyFileError(f"unknown observation layout {layout!r}; this version builds "
                                  f"{', '.join(LAYOUTS)}")
        _, frames, n_act = LAYOUTS[layout]
        self.layout = layout
        self.angles = np.zeros((*shape, frames, 2))
        self.actions = np.zeros((*shape, n_act))

    def start(self, y: np.ndarray, mask=None) -> None:
        """An episode starts at measurement ``y`` (``(..., 4)``; ``mask`` picks the lanes)."""
        y = np.asarray(y, dtype=np.float64)
        if mask is None:
            self.angles[...] = y[..., None, :2]
            self.actions[...] = 0.0
        else:
            self.angles[mask] = y[mask][:, None, :2]
            self.actions[mask] = 0.0

    def push(self, y: np.ndarray) -> None:
        """The next measurement of every lane."""
        y = np.asarray(y, dtype=np.float64)
        self.angles[..., 1:, :] = self.angles[..., :-1, :].copy()
        self.angles[..., 0, :] = y[..., :2]

    def act(self, a) -> None:
        """The action (in [-1, 1]) just taken by every lane."""
        if self.actions.shape[-1]:
            self.actions[..., 1:] = self.actions[..., :-1].copy()
            self.actions[..., 0] = np.clip(a, -1.0, 1.0)


def forward(layers: list[tuple[np.ndarray, np.ndarray]], obs: np.ndarray) -> np.ndarray:
    """The deterministic actor: ReLU hidden layers, then tanh; ``obs`` ``(..., n_obs)``, the
    action ``(..., n_act)`` in [-1, 1].  Computed in float64 from float32 weights."""
    h = np.asarray(obs, dtype=np.float64)
    for w, b in layers[:-1]:
        h = np.maximum(h @ w.T + b, 0.0)
    w, b = layers[-1]
    return np.tanh(h @ w.T + b)


@dataclass(frozen=True)
class Policy:
    """A loaded policy file: the layers and the metadata (module docstring)."""

    layers: list[tuple[np.ndarray, np.ndarray]]
    layout: str
    rate: float
    v_max: float
    sensors: dict
    balance: str = "none"          # "lqr": trained to hand over to the LQR at the catch angle
    obs_high: list | None = None   # filtered-v1: the bounds of the observation
    record: dict = field(default_factory=dict)  # how it was trained and what it measured

    def meta(self) -> dict:
        d = asdict(self)
        d.pop("layers")
        return {"format": FORMAT, "version": FORMAT_VERSION, **d}


def save_policy(path, layers, *, layout: str, rate: float, v_max: float, sensors,
                balance: str = "none", obs_high=None, record: dict | None = None) -> Policy:
    """Write a policy file (written whole or not at all) and return it as loaded."""
    if layout not in LAYOUTS:
        raise PolicyFileError(f"unknown observation layout {layout!r}")
    arrays = {}
    for i, (w, b) in enumerate(layers):
        arrays[f"W{i}"] = np.asarray(w, dtype=np.float32)
        arrays[f"b{i}"] = np.asarray(b, dtype=np.float32)
    pol = Policy(layers=[(arrays[f"W{i}"], arrays[f"b{i}"]) for i in range(len(layers))],
                 layout=layout, rate=float(rate), v_max=float(v_max), sensors=sensor_dict(sensors),
                 balance=balance, obs_high=None if obs_high is None else
                 [float(v) for v in obs_high], record=dict(record or {}))
    _check(pol, str(path))
    arrays["meta"] = np.array(json.dumps(pol.meta()))
    path = Path(path)
    import io  # noqa: PLC0415  (only a writer needs the in-memory buffer)

    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write(path, buf.getvalue())
    return pol


def load_policy(path) -> Policy:
    """Read a policy file; :class:`PolicyFileError` (one line) if it is not one this version
    can run."""
    name = str(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise PolicyFileError(f"policy file {name}: no such file") from None
    except (OSError, ValueError) as exc:
        raise PolicyFileError(f"policy file {name}: not a policy file ({exc})") from None
    if "meta" not in data:
        raise PolicyFileError(f"policy file {name}: no metadata (not a {FORMAT} file)")
    try:
        meta = json.loads(str(data["meta"]))
    except json.JSONDecodeError:
        raise PolicyFileError(f"policy file {name}: its metadata is not JSON") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise PolicyFileError(f"policy file {name}: not a {FORMAT} file")
    if meta.get("version") != FORMAT_VERSION:
        raise PolicyFileError(f"policy file {name}: format version {meta.get('version')!r}, "
                              f"this version reads {FORMAT_VERSION}")
    layout = meta.get("layout")
    if layout not in LAYOUTS:
        raise PolicyFileError(f"policy file {name}: observation layout {layout!r} is not one "
                              f"this version builds ({', '.join(LAYOUTS)})")
    n = sum(1 for k in data if k.startswith("W"))
    try:
        layers = [(data[f"W{i}"], data[f"b{i}"]) for i in range(n)]
        pol = Policy(layers=layers, layout=layout, rate=float(meta["rate"]),
                     v_max=float(meta["v_max"]), sensors=dict(meta["sensors"]),
                     balance=str(meta.get("balance", "none")), obs_high=meta.get("obs_high"),
                     record=dict(meta.get("record", {})))
    except (KeyError, TypeError, ValueError) as exc:
        raise PolicyFileError(f"policy file {name}: incomplete ({exc})") from None
    _check(pol, name)
    return pol


def _check(pol: Policy, name: str) -> None:
    """The layers chain from the layout's observation to one action; rate and scale sane."""
    size = LAYOUTS[pol.layout][0]
    if not pol.layers:
        raise PolicyFileError(f"policy file {name}: no layers")
    for i, (w, b) in enumerate(pol.layers):
        if w.ndim != 2 or b.shape != (w.shape[0],) or w.shape[1] != size:
            raise PolicyFileError(f"policy file {name}: layer {i} has shape {w.shape} with "
                                  f"bias {b.shape}, expected {size} inputs")
        if not (np.all(np.isfinite(w)) and np.all(np.isfinite(b))):
            raise PolicyFileError(f"policy file {name}: layer {i} has non-finite weights")
        size = w.shape[0]
    if size != 1:
        raise PolicyFileError(f"policy file {name}: {size} actions, expected 1")
    if not (math.isfinite(pol.rate) and pol.rate > 0 and math.isfinite(pol.v_max)
            and pol.v_max > 0):
        raise PolicyFileError(f"policy file {name}: rate and v_max must be positive")
    if pol.layout == "filtered-v1" and (pol.obs_high is None or len(pol.obs_high) != 6):
        raise PolicyFileError(f"policy file {name}: layout filtered-v1 needs obs_high (6)")
    unknown = set(pol.sensors) - set(SENSOR_FIELDS)
    if unknown:
        raise PolicyFileError(f"policy file {name}: unknown sensor settings {sorted(unknown)}")


def sensor_dict(sensors) -> dict:
    """The settings of a sensor chain (a ``furuta.Sensors`` or a dict of its fields)."""
    d = asdict(sensors) if is_dataclass(sensors) else dict(sensors)
    return {k: d[k] for k in SENSOR_FIELDS if k in d}


class PolicyController:
    """A policy file as a controller ``step(t, y) -> volts`` of the measurement ``y = [theta,
    alpha, theta', alpha']`` (alpha = 0 hanging, pi upright), called at :attr:`rate` with its
    voltage held in between; ``path`` None: the shipped policy."""

    name = "policy"

    def __init__(self, path=None):
        self.path = SHIPPED if path is None else Path(path)
        self.policy = load_policy(self.path)
        p = self.policy
        self.rate = p.rate
        self.v_max = p.v_max
        self.layout = p.layout
        self.balance = p.balance
        self._layers = [(w.astype(np.float64), b.astype(np.float64)) for w, b in p.layers]
        self._high = None if p.obs_high is None else np.asarray(p.obs_high, dtype=np.float64)
        self.history = History(p.layout)
        self._started = False

    def reset(self) -> None:
        """Forget the history: the next step starts an episode."""
        self.history = History(self.layout)
        self._started = False

    def observation(self, y) -> np.ndarray:
        """Take measurement ``y`` into the history and return the observation."""
        y = np.asarray(y, dtype=np.float64)
        if self._started:
            self.history.push(y)
        else:
            self.history.start(y)
            self._started = True
        h = self.history
        return observe(self.layout, h.angles, h.actions, self.rate, y, self._high)

    def action(self, obs: np.ndarray) -> float:
        """The actor's action in [-1, 1] for one observation."""
        return float(forward(self._layers, obs)[0])

    def step(self, t: float, y) -> float:
        """Volts for measurement ``y`` at time ``t`` (held until the next call)."""
        a = self.action(self.observation(y))
        self.history.act(a)
        return a * self.v_max

    __call__ = step

    def check_run(self, rate: float, sensors) -> str | None:
        """One line naming why this policy cannot run in a loop at ``rate`` [Hz] with
        ``sensors``, or None."""
        ratio = float(rate) / self.rate
        if not (math.isfinite(ratio) and ratio >= 1.0 - 1e-9
                and abs(ratio - round(ratio)) <= 1e-9 * ratio):
            return (f"policy {self.path.name} runs at {self.rate:g} Hz: the loop rate "
                    f"{float(rate):g} Hz is not a whole multiple of it")
        have = sensor_dict(sensors)
        for key in LAYOUT_SENSORS[self.layout]:
            want = self.policy.sensors.get(key)
            if want is not None and have.get(key) != want:
                return (f"policy {self.path.name} was trained with sensors {key}={want!r}, "
                        f"the run has {key}={have.get(key)!r}")
        return None

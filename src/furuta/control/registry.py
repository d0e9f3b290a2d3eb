"""Named controllers (the command line's ``--controller``) built from gains and a model.

The names are generated from the law registry (:data:`furuta.control.laws.SWING_LAWS`): each
law ``NAME`` gives ``NAME`` (swing-up only) and ``NAME+lqr`` (swing-up, then the balance LQR),
and ``lqr`` is the balance LQR alone.  Every gain of every law, of the supervisor and of the
LQR design is known by its key (:data:`GAINS`), from which the command line, the sweeps and
:data:`DEFAULT_GAINS` are generated.
"""

from __future__ import annotations

import math

import numpy as np

from furuta.control.constant import Constant
from furuta.control.external import (
    POLICY,
    PythonLaw,
    make_python_controller,
    python_controllers,
    shipped_policy,
)
from furuta.control.feedback_linearization import controller_model
from furuta.control.gains import ControllerError, GainInfo, gains_of, markdown_table
from furuta.control.laws import SWING_LAWS, law_named
from furuta.control.lqr import DEFAULT_Q, LQR, LQRWeights
from furuta.control.supervisor import Supervisor
from furuta.plant.dynamics import plant_array
from furuta.plant.params import Params


def owns_balance(law) -> bool:
    """Whether a law balances the pendulum itself (``traj``: only ``NAME+lqr`` exists, run
    without the supervisor's catch)."""
    return bool(getattr(law, "owns_balance", False))


def planned(name: str) -> bool:
    """Whether controller ``name`` is planned before the run (``traj+lqr``): it is built from
    its plan, a table made above this layer (``build_controller(..., table=...)``)."""
    return owns_balance(law_named(name.partition("+")[0]))


def is_python(name: str) -> bool:
    """Whether controller ``name`` is a Python controller (``NAME`` or ``NAME+lqr``,
    :mod:`furuta.control.external`): it runs in the engines that step the loop from Python."""
    return name.partition("+")[0] in python_controllers()


def _names() -> tuple[str, ...]:
    out = []
    for law in SWING_LAWS:
        if getattr(law, "external", False):
            continue
        if not owns_balance(law):
            out.append(law.name)
        if law.with_lqr:
            out.append(law.name + "+lqr")
    for name in python_controllers():
        if name in out or name + "+lqr" in out or name == "lqr":
            raise ImportError(f"furuta: the Python controller plugin named {name!r} takes the "
                              "name of a compiled law: give it a name of its own")
        out += [name, name + "+lqr"]
    return (*out, "lqr")


#: every named controller
CONTROLLERS: tuple[str, ...] = _names()


def _gain_table() -> dict[str, tuple[type, GainInfo]]:
    table: dict[str, tuple[type, GainInfo]] = {}
    for owner in (*SWING_LAWS, Supervisor, LQRWeights):
        for info in gains_of(owner):
            if info.key in table:
                raise TypeError(f"gain key {info.key!r} of {owner.__name__} is already used by "
                                f"{table[info.key][0].__name__}")
            table[info.key] = (owner, info)
    return table


#: gain key -> (the class that declares it, its declaration)
GAINS: dict[str, tuple[type, GainInfo]] = _gain_table()

#: default of every gain by key (command-line flags and sweep names use these keys)
DEFAULT_GAINS: dict[str, float | None] = {k: info.default for k, (_, info) in GAINS.items()}


def gains_used_by(name: str) -> tuple[str, ...]:
    """The gain keys that controller ``name`` reads (its law's, the supervisor's, the LQR's)."""
    swing_name, _, bal = name.partition("+")
    owners: list[type] = [Supervisor]
    law = law_named(swing_name)
    if law is not None:
        owners.append(law)
    if bal == "lqr" or swing_name == "lqr":
        owners.append(LQRWeights)
    return tuple(k for k, (owner, _) in GAINS.items() if owner in owners)


def effective_gains(name: str) -> set[str]:
    """The gain keys that change what controller ``name`` does: the gains it reads
    (:func:`gains_used_by`) less the supervisor's that its structure never consults
    (``release`` needs a swing-up and a balance part, the kick a swing-up)."""
    if planned(name):  # its gains are its plan's
        return set()
    keys = set(gains_used_by(name))
    swing, _, bal = name.partition("+")
    has_swing, has_lqr = swing != "lqr", bal == "lqr" or swing == "lqr"
    if not (has_swing and has_lqr):
        keys.discard("release")
    if not has_swing:
        keys -= {"kick_voltage", "kick_time"}
    return keys


def reads_model(name: str) -> bool:
    """Whether controller ``name`` reads its model (every law but the constant voltage does;
    an LQR is designed on it)."""
    swing, _, bal = name.partition("+")
    if is_python(name):  # its model is its LQR's
        return bal == "lqr"
    return bal == "lqr" or swing == "lqr" or law_named(swing) is not Constant


#: the swing-up laws whose voltage does not go through the model's feedback linearization:
#: the constant voltage (no model) and the courseware law (``V = Rm mr Lr u / kt``,
#: :func:`furuta.control.quanser.quanser_voltage`).  A law of another package says so with a
#: class attribute ``linearizes = False``.
_NOT_LINEARIZED = ("none", "quanser")


def linearizes(name: str) -> bool:
    """Whether the swing-up of controller ``name`` goes through the feedback linearization of
    its model, the only part that ``--compensate-damping`` and ``--fl-dp`` change (``lqr``
    alone has no swing-up)."""
    swing = name.partition("+")[0]
    law = law_named(swing)
    if law is None:
        return False
    return bool(getattr(law, "linearizes", law.name not in _NOT_LINEARIZED))


def voltage_problem(what: str, key: str, value: float | None, v_max: float) -> str | None:
    """Why gain ``key`` cannot be ``value`` under the voltage limit ``v_max`` [V], or None.

    A voltage gain (unit V: the constant ``voltage``, ``kick_voltage``) beyond the limit would be
    saturated by the amplifier without a word; the command line and the sweeps refuse it.

    Parameters
    ----------
    what : str
        How the message names the gain, followed by the value (``"--voltage "``,
        ``"voltage="``).
    key : str
        The gain's key (:data:`GAINS`).
    value : float or None
        The value given (None: not given).
    v_max : float
        The voltage limit [V].

    Returns
    -------
    str or None
        The one-line reason, or None if the value is fine.
    """
    if key not in GAINS or GAINS[key][1].unit != "V" or value is None or abs(value) <= v_max:
        return None
    return (f"{what}{value:g} V is beyond the voltage limit v_max = {v_max:g} V (the amplifier "
            f"would deliver {math.copysign(v_max, value):g} V): give at most {v_max:g} V, or "
            "raise --v-max")


def reads_damping(name: str) -> bool:
    """Whether ``--compensate-damping`` and ``--fl-dp`` change what controller ``name`` does:
    they change the model that its feedback linearization cancels (:func:`linearizes`) and the
    model that its LQR is designed on (``lqr``, ``NAME+lqr``)."""
    swing, _, bal = name.partition("+")
    return linearizes(name) or "lqr" in (swing, bal)


def hands_over(name: str) -> bool:
    """Whether controller ``name`` hands a swing-up over to the LQR (``NAME+lqr``): only then
    does its ``catch`` threshold change what it does (elsewhere it sets only when the run's
    metrics count the pendulum as caught)."""
    swing, _, bal = name.partition("+")
    return bal == "lqr" and swing != "lqr"


def build_controller(name: str, model: np.ndarray | Params, *, lqr_q=DEFAULT_Q, table=None,
                     options: dict | None = None, **gains) -> Supervisor:
    """Build the controller named ``name``, designed on and carrying its model.

    The result is a :class:`~furuta.control.supervisor.Supervisor` designed on the controller's
    model array ``model``, or on the model of the parameters ``model``
    (``controller_model(plant_array(params))``, eq. (1) without damping).

    Parameters
    ----------
    name : str
        One of :data:`CONTROLLERS`: a swing-up law (``tecs``, ``astrom``, ``quanser``,
        ``tecs-energy``, ``none``), the law followed by the balance LQR (``tecs+lqr``, ...), or
        ``lqr`` alone.
    model : numpy.ndarray or Params
        The controller's plant array (:func:`furuta.controller_model`), or parameters whose
        model it is (``controller_model(plant_array(model))``).
    lqr_q : array_like, default (5.0, 1.0, 1.0, 1.0)
        The LQR's state weight (:meth:`furuta.LQR.design`).
    table : numpy.ndarray or None, default None
        The ready table of a law that is planned before the run (``traj+lqr``:
        ``furuta.studies.optimal.tracking.traj_lqr_controller`` makes it); None for the others.
    options : dict or None, default None
        A Python controller's own options (``policy``: ``{"path": FILE}``), handed to its
        class; None for the others.
    **gains : float or None
        Gains by key (the ``--`` flags without dashes, e.g. ``kappa``, ``af_k``, ``catch``;
        :data:`furuta.control.registry.GAINS` lists them); None means the default.

    Returns
    -------
    Supervisor
        The controller, carrying ``model``.

    Raises
    ------
    ControllerError
        For an unknown name, an unknown gain key or a gain out of its bounds.

    Examples
    --------
    >>> import furuta
    >>> pm = furuta.controller_model(furuta.plant_array(furuta.Params()))
    >>> c = furuta.build_controller("astrom+lqr", pm, af_k=30)
    >>> type(c.swing).__name__, c.swing.k, c.balance is not None
    ('AstromFuruta', 30, True)
    >>> furuta.build_controller("tecs+lqr", furuta.Params()).model.tolist() == pm.tolist()
    True
    """
    if isinstance(model, Params):
        model = controller_model(plant_array(model))
    if name not in CONTROLLERS:
        raise ControllerError(
            f"unknown controller {name!r}; choose from {', '.join(CONTROLLERS)}")
    unknown = set(gains) - set(DEFAULT_GAINS)
    if unknown:
        raise ControllerError(f"unknown controller gain {sorted(unknown)[0]!r}")
    g = {**DEFAULT_GAINS, **{k: v for k, v in gains.items() if v is not None}}
    swing_name, _, bal = name.partition("+")
    if options is not None and not is_python(name):
        raise ControllerError(f"{name} takes no options (only a Python controller does)")
    if is_python(name):
        if swing_name == POLICY and (options or {}).get("path") is None:
            # the shipped policy made for this structure: with the LQR catch, or on its own
            options = {**(options or {}), "path": shipped_policy(bool(bal))}
        swing = PythonLaw(controller=make_python_controller(swing_name, options))
        if getattr(swing.controller, "balance", "none") == "lqr" and not bal:
            raise ControllerError(f"{name}: the policy was trained to hand over to the LQR "
                                  f"near upright and cannot balance by itself: run it as "
                                  f"{swing_name}+lqr")
        balance = LQR.design(model, Q=lqr_q, R=LQRWeights(lqr_r=g["lqr_r"]).lqr_r) if bal else None
        return Supervisor(swing=swing, balance=balance, model=model,
                          **{i.field: g[i.key] for i in gains_of(Supervisor)})
    law = law_named(swing_name)
    if owns_balance(law):
        return Supervisor(swing=law(plan=table), balance=None, model=model,
                          **{i.field: g[i.key] for i in gains_of(Supervisor)})
    if table is not None:
        raise ControllerError(f"{name} reads no table")
    swing = None if law is None else law(**{i.field: g[i.key] for i in law.gains()})
    balance = None
    if bal == "lqr" or swing_name == "lqr":
        weights = LQRWeights(lqr_r=g["lqr_r"])
        balance = LQR.design(model, Q=lqr_q, R=weights.lqr_r)
    return Supervisor(swing=swing, balance=balance, model=model,
                      **{i.field: g[i.key] for i in gains_of(Supervisor)})


def gains_markdown(builtin_only: bool = True) -> str:
    """Every gain of every registered law (the package's own unless ``builtin_only`` is
    False), the supervisor and the LQR, one table per owner."""
    owners: dict[type, None] = {}
    for owner, _ in GAINS.values():
        if not builtin_only or owner.__module__.startswith("furuta."):
            owners.setdefault(owner, None)
    parts = []
    for owner in owners:
        title = getattr(owner, "title", "") or owner.__name__
        name = getattr(owner, "name", "")
        head = f"`{owner.__name__}`" + (f" (`--controller {name}`)" if name else "")
        parts.append(f"{head}, {title}:\n\n{markdown_table(owner)}")
    return "\n\n".join(parts)

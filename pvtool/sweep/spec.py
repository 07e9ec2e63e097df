"""The sweep spec: a TOML file of scenarios, uncertain plant parameters and a design.

Layout (every key is checked; an error is one line naming the file and the key, exit
code 2)::

    [sweep]
    format = 1              # layout version
    name = "robustness"     # shown in reports
    design = "lhs"          # random | lhs | sobol (Saltelli design, for Sobol indices)
                            # | corners (two-level orthogonal array of the ranges' ends)
    samples = 64            # random/lhs: parameter sets; sobol: base points, a power of 2;
                            # corners: optional, the array's rows
    seed = 1                # same spec and seed: the same results
    chunk = 8               # runs per task (optional; a task should take a few seconds)
    bootstrap = 999         # resamples of the Sobol indices' intervals (optional)

    [[scenario]]            # one or more; every parameter set runs on each
    trajectory = "slow"     # preset or trajectory TOML (relative to the spec file)
    controllers = ["offside", "constp0"]
    supply = "constant"     # optional: constant | load-sensing ("" the model's)
    payload = "0"           # optional: kg or a schedule "0@0,25@4.8" (kg @ s)
    disturbance = "0"       # optional: N m or a schedule (N m @ s)

    [parameters]            # applied to the simulated plant only
    beta = {uniform = [0.7, 1.3]}     # a distribution: uniform, loguniform, normal
    Tc = {value = 30.0}               # or a fixed value (not sampled)

The parameter names, and what a value means, are in :data:`PARAMETERS`. With
``design = "sobol"`` the parameter sets are Saltelli's A, B and AB_i matrices (as
:func:`scipy.stats.sobol_indices` builds them): ``samples x (d + 2)`` sets for ``d``
sampled parameters, ``samples`` a power of 2. With ``design = "corners"`` every sampled
parameter has a range (``uniform`` or ``loguniform``) and each set takes each parameter
at its low or high end, as the columns of a Hadamard matrix say: :func:`corner_rows`
sets for ``d`` sampled parameters; ``samples`` may be left out (it must then equal that
count).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pvtool.control.registry import controller_names
from pvtool.control.trajectory import PRESETS, TrajectorySpec, get_trajectory
from pvtool.errors import InputError, check_format
from pvtool.model.params import SUPPLY_MODELS
from pvtool.sim.schedule import Schedule, parse_schedule
from pvtool.tomlfile import read_toml

#: Layout version of the spec this pvtool reads.
SPEC_FORMAT = 1
#: Designs: ``random`` (independent uniform draws), ``lhs`` (Latin hypercube), ``sobol``
#: (scrambled Sobol' points in Saltelli's A/B/AB layout), ``corners`` (a two-level
#: orthogonal array: each parameter at an end of its range).
DESIGNS = ("random", "lhs", "sobol", "corners")
#: Distributions with two ends, which the corners design takes.
RANGES = ("uniform", "loguniform")
#: Distributions of a sampled parameter and the meaning of their two numbers.
DISTRIBUTIONS = {"uniform": "low, high", "loguniform": "low, high (> 0)",
                 "normal": "mean, standard deviation (> 0)"}
#: Uncertain plant parameters: name -> (what a value is, unit). ``factor``: multiplies the
#: model's value; ``shift``: added to it; ``value``: replaces it.
PARAMETERS = {
    "beta": ("factor on the bulk modulus beta", "-"),
    "K": ("factor on every flow table (five cartridges and the four-way valve)", "-"),
    **{f"K{i}": (f"factor on the flow table of cartridge v{i}", "-") for i in range(1, 6)},
    "Kc": ("factor on the four-way valve's flow table", "-"),
    **{f"db{i}": (f"shift of the deadband of cartridge v{i}", "V") for i in range(1, 6)},
    "wv": ("factor on the valves' natural frequency wv ([valve_dynamics])", "-"),
    "Gc0": ("factor on the gravity torque Gc0", "-"),
    "Df": ("factor on the viscous damping Df", "-"),
    "Tc": ("Coulomb friction torque (value)", "N m"),
    "payload": ("payload (value; replaces the scenario's)", "kg"),
    "Ps": ("factor on the supply pressure Ps (and the pump's relief P_max)", "-"),
}
_SWEEP_KEYS = {"format", "name", "design", "samples", "seed", "chunk", "bootstrap"}
_SCENARIO_KEYS = {"trajectory", "controllers", "supply", "payload", "disturbance"}
#: Runs per task when the spec does not say (about 3 s of the slow move).
DEFAULT_CHUNK = 8
#: Bootstrap resamples of the Sobol indices' confidence intervals when the spec does not
#: say.
DEFAULT_BOOTSTRAP = 999


@dataclass(frozen=True)
class Distribution:
    """A parameter's distribution (``kind`` of :data:`DISTRIBUTIONS`, or ``value`` for a
    fixed one) and its two numbers ``a``, ``b`` (``b`` unused for ``value``)."""

    kind: str
    a: float
    b: float = 0.0

    @property
    def sampled(self) -> bool:
        """Whether the design draws it (not a fixed value)."""
        return self.kind != "value"


@dataclass(frozen=True)
class Parameter:
    """An uncertain plant parameter: its name (:data:`PARAMETERS`) and distribution."""

    name: str
    dist: Distribution


@dataclass(frozen=True)
class SweepScenario:
    """One scenario of the sweep: trajectory, the controllers run on it, supply (""
    for the model's), payload and disturbance schedules, and the trajectory as given to
    ``pvtool simulate --trajectory`` (a preset name or the file's path)."""

    trajectory: TrajectorySpec
    controllers: tuple[str, ...]
    supply: str = ""
    payload: Schedule = Schedule.constant(0.0, "step")
    disturbance: Schedule = Schedule.constant(0.0, "linear")
    trajectory_ref: str = "slow"


@dataclass(frozen=True)
class SweepSpec:
    """A whole sweep (module docstring): where it came from, its name, design, sample
    count, seed, runs per task, scenarios, parameters (in file order) and bootstrap
    resamples of the Sobol intervals."""

    source: str
    name: str
    design: str
    samples: int
    seed: int
    chunk: int
    scenarios: tuple[SweepScenario, ...]
    parameters: tuple[Parameter, ...]
    bootstrap: int = DEFAULT_BOOTSTRAP

    @property
    def sampled(self) -> tuple[Parameter, ...]:
        """The parameters the design draws (the fixed ones left out)."""
        return tuple(p for p in self.parameters if p.dist.sampled)


def _int(src: str, key: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise InputError(f"{src}: {key} must be a whole number >= {low}, got {value!r}")
    return value


def _str(src: str, key: str, value: Any) -> str:
    if not isinstance(value, str):
        raise InputError(f"{src}: {key} must be a string, got {value!r}")
    return value


def _unknown(src: str, where: str, table: dict, allowed: set[str]) -> None:
    extra = sorted(set(table) - allowed)
    if extra:
        raise InputError(f"{src}: {where}{extra[0]}: unknown key; allowed: "
                         f"{', '.join(sorted(allowed))}")


def parse_distribution(src: str, key: str, value: Any) -> Distribution:
    """A parameter's table ``{uniform = [lo, hi]}``, ``{normal = [mean, sd]}``,
    ``{loguniform = [lo, hi]}`` or ``{value = x}``; ``InputError`` naming ``key``."""
    if not isinstance(value, dict) or len(value) != 1:
        raise InputError(f"{src}: {key} must be a table with one of "
                         f"{', '.join([*DISTRIBUTIONS, 'value'])}, got {value!r}")
    (kind, nums), = value.items()
    if kind == "value":
        if isinstance(nums, bool) or not isinstance(nums, int | float) \
                or not math.isfinite(nums):
            raise InputError(f"{src}: {key}.value must be a finite number, got {nums!r}")
        return Distribution("value", float(nums))
    if kind not in DISTRIBUTIONS:
        raise InputError(f"{src}: {key}.{kind}: unknown distribution; choose one of "
                         f"{', '.join([*DISTRIBUTIONS, 'value'])}")
    ok = isinstance(nums, list) and len(nums) == 2 and all(
        isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
        for x in nums)
    if not ok:
        raise InputError(f"{src}: {key}.{kind} must be two finite numbers "
                         f"({DISTRIBUTIONS[kind]}), got {nums!r}")
    a, b = float(nums[0]), float(nums[1])
    if kind in ("uniform", "loguniform") and not a < b:
        raise InputError(f"{src}: {key}.{kind}: low {a:g} must be below high {b:g}")
    if kind == "loguniform" and a <= 0:
        raise InputError(f"{src}: {key}.{kind}: low {a:g} must be > 0")
    if kind == "normal" and b <= 0:
        raise InputError(f"{src}: {key}.{kind}: standard deviation {b:g} must be > 0")
    return Distribution(kind, a, b)


def corner_rows(d: int) -> int:
    """Parameter sets of the corners design for ``d`` sampled parameters: the smallest
    ``2^k`` with ``2^k - 1 >= d`` (the columns of a ``2^k`` Hadamard matrix but its
    first)."""
    return 1 << max(d, 1).bit_length()


def _corner_samples(src: str, params: tuple[Parameter, ...], n: Any, n_key: str) -> int:
    """The corners design's set count; ``InputError`` naming a parameter without a range
    or a ``samples`` of another count."""
    for p in params:
        if p.dist.sampled and p.dist.kind not in RANGES:
            raise InputError(f"{src}: parameters.{p.name}.{p.dist.kind}: the corners design "
                             f"takes the ends of a range ({' or '.join(RANGES)})")
    d = sum(p.dist.sampled for p in params)
    rows = corner_rows(d)
    if n is not None and (isinstance(n, bool) or n != rows):
        raise InputError(f"{src}: {n_key} = {n!r}: the corners design has {rows} parameter "
                         f"sets for {d} sampled parameters; leave it out or give {rows}")
    return rows


def _scenario(src: str, i: int, table: Any, base: Path) -> SweepScenario:
    where = f"scenario[{i}]."
    if not isinstance(table, dict):
        raise InputError(f"{src}: scenario[{i}] must be a table")
    _unknown(src, where, table, _SCENARIO_KEYS)
    if "trajectory" not in table or "controllers" not in table:
        missing = "trajectory" if "trajectory" not in table else "controllers"
        raise InputError(f"{src}: {where}{missing}: missing")
    ref = _str(src, where + "trajectory", table["trajectory"])
    path = ref if ref in PRESETS or Path(ref).is_absolute() else str(base / ref)
    try:
        traj = get_trajectory(path)
    except InputError as err:
        raise InputError(f"{src}: {where}trajectory: {err}") from None
    ctrls = table["controllers"]
    if not isinstance(ctrls, list) or not ctrls or not all(isinstance(c, str) for c in ctrls):
        raise InputError(f"{src}: {where}controllers must be a non-empty list of names")
    for c in ctrls:
        if c not in controller_names():
            raise InputError(f"{src}: {where}controllers: unknown controller {c!r}; choose "
                             f"from {', '.join(controller_names())}")
    supply = _str(src, where + "supply", table.get("supply", ""))
    if supply and supply not in SUPPLY_MODELS:
        raise InputError(f"{src}: {where}supply: {supply!r}; choose one of "
                         f"{', '.join(SUPPLY_MODELS)}")
    payload = parse_schedule(str(table.get("payload", "0")), f"{src}: {where}payload",
                             "step", unit="kg", nonnegative=True)
    dist = parse_schedule(str(table.get("disturbance", "0")), f"{src}: {where}disturbance",
                          "linear", unit="N m")
    return SweepScenario(traj, tuple(ctrls), supply, payload, dist, path)


def load_spec(path: str | Path, samples: int | None = None,
              seed: int | None = None) -> SweepSpec:
    """Read and check a sweep spec; ``samples`` and ``seed`` (the command line's
    ``--samples``/``--seed``) override the file's. ``InputError`` naming the key."""
    path = Path(path)
    src = str(path)
    doc = read_toml(path)
    _unknown(src, "", doc, {"sweep", "scenario", "parameters"})
    head = doc.get("sweep")
    if not isinstance(head, dict):
        raise InputError(f"{src}: [sweep]: missing table")
    _unknown(src, "sweep.", head, _SWEEP_KEYS)
    check_format(src, "sweep.format", head.get("format"), SPEC_FORMAT)
    design = _str(src, "sweep.design", head.get("design", "lhs"))
    if design not in DESIGNS:
        raise InputError(f"{src}: sweep.design: {design!r}; choose one of {', '.join(DESIGNS)}")
    n = samples if samples is not None else head.get("samples")
    n_key = "--samples" if samples is not None else "sweep.samples"
    if design != "corners":  # the corners design's count follows from its parameters
        n = _int(src, n_key, n, 1)
    if design == "sobol" and n & (n - 1):
        raise InputError(f"{src}: {n_key} = {n}: the sobol design needs a power of 2 "
                         f"(Sobol' balance properties; e.g. {1 << n.bit_length()})")
    s = seed if seed is not None else head.get("seed", 0)
    s = _int(src, "--seed" if seed is not None else "sweep.seed", s, 0)
    chunk = _int(src, "sweep.chunk", head.get("chunk", DEFAULT_CHUNK), 1)
    boot = _int(src, "sweep.bootstrap", head.get("bootstrap", DEFAULT_BOOTSTRAP), 9)
    scen = doc.get("scenario")
    if not isinstance(scen, list) or not scen:
        raise InputError(f"{src}: [[scenario]]: at least one scenario is needed")
    scenarios = tuple(_scenario(src, i, t, path.parent) for i, t in enumerate(scen))
    ptab = doc.get("parameters", {})
    if not isinstance(ptab, dict):
        raise InputError(f"{src}: [parameters] must be a table")
    _unknown(src, "parameters.", ptab, set(PARAMETERS))
    params = tuple(Parameter(k, parse_distribution(src, f"parameters.{k}", v))
                   for k, v in ptab.items())
    if "K" in ptab and any(f"K{i}" in ptab for i in range(1, 6)):
        raise InputError(f"{src}: parameters.K: not together with K1..K5 (K scales them all)")
    if not any(p.dist.sampled for p in params):
        raise InputError(f"{src}: [parameters]: no sampled parameter (only fixed values)")
    if design == "corners":
        n = _corner_samples(src, params, n, n_key)
    name = _str(src, "sweep.name", head.get("name", path.stem))
    return SweepSpec(src, name, design, n, s, chunk, scenarios, params, boot)


def spec_record(spec: SweepSpec) -> dict[str, Any]:
    """The spec as ``sweep.json`` records it (and as its fingerprint hashes it)."""
    return {
        "name": spec.name, "design": spec.design, "samples": spec.samples,
        "seed": spec.seed, "chunk": spec.chunk, "bootstrap": spec.bootstrap,
        "scenarios": [{"trajectory": s.trajectory_ref, "trajectory_spec":
                       {k: getattr(s.trajectory, k) for k in s.trajectory.__dataclass_fields__},
                       "controllers": list(s.controllers), "supply": s.supply,
                       "payload": s.payload.text, "disturbance": s.disturbance.text}
                      for s in spec.scenarios],
        "parameters": [{"name": p.name, "kind": p.dist.kind, "a": p.dist.a, "b": p.dist.b,
                        "meaning": PARAMETERS[p.name][0], "unit": PARAMETERS[p.name][1]}
                       for p in spec.parameters],
    }

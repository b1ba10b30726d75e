"""Falsification: the least robust start of a scenario for a specification.

The search box
--------------
A point ``x ∈ [-1, 1]^7`` is the start ::

    q0(x) = q0 + radians(k · joint_sigma_deg · x)        (k = box_sigmas, default 3)

and, with ``uncertainty=True``, two more coordinates ``y ∈ [-1, 1]^2`` set the controller's
``focal_error = 0.05 y_1`` and ``depth_error = 0.2 y_2`` (:data:`UNCERTAINTY_BOX`).

The objective is the robustness ``ρ(x)`` of the spec (:mod:`ebvs_hybrid.analysis.specs`) on the run
from ``q0(x)``, minimised. A start the scenario refuses (a joint outside its limits, the
target behind the camera or not wholly in the image) gets :data:`PENALTY`, larger than any
robustness, so the search stays among valid starts.

The optimiser (``method``) is CMA-ES from the ``cma`` package (the default: ``x0 = 0``,
``σ0 = 0.3``, the box as its bounds, cma's default population) or
:func:`scipy.optimize.differential_evolution` (seeded, ``polish=False``,
``updating="deferred"``, ``vectorized=True``, a Latin-hypercube population of
``max(5, min(15, budget // 10))``); both use exactly ``budget`` runs (what no whole
generation fits in is spent on uniform draws). ``method="random"`` (:func:`random_search`)
draws ``budget`` uniform points of the same box with the same evaluator: the baseline. Each
generation is evaluated at once. On the sampled engine it runs on the batch path
(:func:`ebvs_hybrid.simulate_batch` with ``q0=`` the generation's starts) where the spec's
robustness is a batch metric exactly (:func:`batch_robustness`: ``visible`` is
``min_border_margin_px``; ``converges`` of a converged run is ``tol - final_error_px``, the
first frame below the tolerance being the last); every other run is simulated on its own
and checked with rtamt. The worst start is then simulated once more on its own and
checked, and that robustness is the one reported, so the scenario written with
:func:`worst_scenario` (which records the strategy and the engine) reproduces it exactly: every start is snapped to
``radians(degrees(q))`` before it is run, so the degrees in the file read back to the same
radians bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ebvs_hybrid.analysis.specs import check
from ebvs_hybrid.errors import ModelError
from ebvs_hybrid.scenario.spec_grammar import Spec, builtin_specs, resolve_specs

__all__ = [
    "falsify",
    "random_search",
    "METHODS",
    "Falsification",
    "worst_scenario",
    "batch_robustness",
    "PENALTY",
    "UNCERTAINTY_BOX",
]

PENALTY = 1e9
UNCERTAINTY_BOX = (("focal_error", 0.05), ("depth_error", 0.2))


@dataclass
class Falsification:
    """The result of a search: the least robust point found, its start and scenario."""

    spec: Spec
    strategy: str
    engine: str
    robustness: float
    q0: np.ndarray
    scenario: Any  # the Scenario searched
    evaluations: int
    method: str
    history: list  # best robustness after each evaluation

    def as_dict(self) -> dict:
        base = self.scenario
        return {
            "spec": self.spec.name,
            "formula": self.spec.formula,
            "strategy": self.strategy,
            "engine": self.engine,
            "method": self.method,
            "robustness": self.robustness,
            "q0_deg": np.degrees(self.q0).tolist(),
            "evaluations": self.evaluations,
            "focal_error": base.uncertainty.focal_error,
            "depth_error": base.uncertainty.depth_error,
        }


class _Objective:
    """ρ at points of the box, counted; PENALTY for refused starts."""

    def __init__(self, sc, strategy, spec, engine, box_sigmas, uncertainty):
        self.sc, self.strategy, self.spec, self.engine = sc, strategy, spec, engine
        self.scale = np.radians(box_sigmas * float(sc.joint_sigma_deg))
        self.uncertainty = uncertainty
        self.n = 0
        self.best = (math.inf, None)
        self.history = []
        self.bar = None  # the progress bar advanced per run (falsify's ``progress``)

    @property
    def dim(self) -> int:
        return self.sc.q0.shape[0] + (len(UNCERTAINTY_BOX) if self.uncertainty else 0)

    def starts(self, pts) -> np.ndarray:
        """The starts (P, n) of points ``pts`` (P, dim), snapped to ``radians(degrees(q))``:
        not every float of radians is ``radians`` of a float of degrees, and a start must
        read back from the file's degrees bit for bit."""
        pts = np.atleast_2d(pts)
        return np.radians(np.degrees(self.sc.q0[None, :] + self.scale * pts[:, : self.sc.q0.shape[0]]))

    def scenario_at(self, x):
        """The scenario of point ``x`` (ModelError for a refused start)."""
        nq = self.sc.q0.shape[0]
        changes = {"q0": self.starts(x)[0]}
        if self.uncertainty:
            unc = {name: float(half * x[nq + i]) for i, (name, half) in enumerate(UNCERTAINTY_BOX)}
            changes["uncertainty"] = dataclasses.replace(self.sc.uncertainty, **unc)
        return self.sc.replace(**changes)

    def single(self, x) -> float:
        from ebvs_hybrid.engines.api import simulate

        try:
            sc = self.scenario_at(x)
        except ModelError:
            return PENALTY
        return check(simulate(sc, strategy=self.strategy, engine=self.engine), sc, [self.spec])[0]["robustness"]

    def __call__(self, X) -> np.ndarray:
        """ρ at the columns of ``X`` (dim, P): scipy's vectorised convention."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        X = X if X.shape[0] == self.dim else X.T
        pts = X.T
        vals = np.full(len(pts), np.nan)
        if self.engine == "sampled" and not self.uncertainty:
            vals = self._batch(pts)
        for i in np.flatnonzero(np.isnan(vals)):
            vals[i] = self.single(pts[i])
        vals = np.where(np.isnan(vals), PENALTY, vals)
        for x, v in zip(pts, vals):
            self.n += 1
            if v < self.best[0]:
                self.best = (float(v), x.copy())
            self.history.append(self.best[0])
        if self.bar is not None:
            self.bar.update(len(pts))
        return vals

    def _batch(self, pts) -> np.ndarray:
        from ebvs_hybrid.engines.sampled.batch import simulate_batch

        q0s = self.starts(pts)
        b = simulate_batch(self.sc, q0=q0s, strategy=self.strategy)
        out = np.full(len(pts), np.nan)
        for i in range(len(pts)):
            rho = batch_robustness(self.spec, self.sc, b, i)
            out[i] = np.nan if rho is None else rho
        return out


def batch_robustness(spec: Spec, sc, b, i) -> float | None:
    """Run ``i`` of batch ``b``: its robustness for ``spec`` when a batch metric gives it
    exactly (PENALTY for a refused start), else None (simulate it on its own)."""
    if not b.valid[i]:
        return PENALTY
    builtin = {s.name: s.formula for s in builtin_specs(sc)}
    if builtin.get(spec.name) != spec.formula:
        return None
    m = b.metrics
    if spec.name == "visible" and np.isfinite(m["min_border_margin_px"][i]):
        return float(m["min_border_margin_px"][i])
    if spec.name == "converges" and bool(m["converged"][i]):
        return float(sc.tolerance_px - m["final_error_px"][i]) + 0.0
    return None


def _population(budget: int) -> int:
    return max(5, min(15, budget // 10))


def _finish(obj: _Objective, method: str) -> Falsification:
    """Simulate the best point on its own, check it, and package the result."""
    from ebvs_hybrid.engines.api import simulate

    rho, x = obj.best
    if x is None or rho >= PENALTY:
        raise ModelError("budget", obj.n, "a budget that reaches at least one valid start")
    sc = obj.scenario_at(x)
    rho = check(simulate(sc, strategy=obj.strategy, engine=obj.engine), sc, [obj.spec])[0]["robustness"]
    return Falsification(obj.spec, obj.strategy, obj.engine, rho, sc.q0.copy(), sc, obj.n, method, obj.history)


def _setup(scenario, strategy, spec, budget, seed, engine, box_sigmas, uncertainty):
    from ebvs_hybrid.engines import Engine
    from ebvs_hybrid.hybrid.automaton import Strategy
    from ebvs_hybrid.scenario.definition import load_scenario

    sc = load_scenario(scenario)
    strategy = Strategy(sc.strategy if strategy is None else getattr(strategy, "value", strategy)).value
    engine = Engine(engine).value
    if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)) or budget < 1:
        raise ModelError("budget", budget, "an integer >= 1")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ModelError("seed", seed, "an integer >= 0")
    if not (isinstance(box_sigmas, (int, float)) and math.isfinite(box_sigmas) and box_sigmas > 0):
        raise ModelError("box_sigmas", box_sigmas, "a number > 0")
    spec = spec if isinstance(spec, Spec) else resolve_specs(sc, [spec], "spec")[0]
    return _Objective(sc, strategy, spec, engine, float(box_sigmas), bool(uncertainty))


METHODS = ("cma", "de", "random")


def falsify(
    scenario,
    strategy=None,
    spec="visible",
    budget=200,
    seed=0,
    engine="sampled",
    box_sigmas=3.0,
    uncertainty=False,
    method="cma",
    progress=False,
) -> Falsification:
    """The least robust start for ``spec`` (a name or a formula) found with exactly
    ``budget`` runs by ``method``: ``"cma"`` (CMA-ES), ``"de"`` (differential evolution) or
    ``"random"`` (uniform draws, the baseline); see the module docstring. ``progress``: the
    runs done on stderr (:func:`ebvs_hybrid.progress.bar`)."""
    from ebvs_hybrid.progress import bar

    if method not in METHODS:
        raise ModelError("method", method, "one of " + ", ".join(METHODS))
    obj = _setup(scenario, strategy, spec, budget, seed, engine, box_sigmas, uncertainty)
    with bar(total=budget, desc=f"falsify {obj.spec.name}", show=bool(progress)) as obj.bar:
        {"cma": _cma, "de": _de, "random": _random}[method](obj, budget, seed)
        _fill(obj, budget, seed)
    obj.bar = None
    return _finish(obj, {"cma": "cma-es", "de": "differential_evolution", "random": "random"}[method])


def _de(obj: _Objective, budget: int, seed: int):
    """scipy's differential evolution: a seeded Latin-hypercube population of
    :func:`_population` points, ``budget // pop - 1`` generations, no polishing."""
    from scipy.optimize import differential_evolution

    pop = _population(budget)
    if budget < pop:
        return
    differential_evolution(
        obj,
        [(-1.0, 1.0)] * obj.dim,
        maxiter=budget // pop - 1,
        seed=seed,
        polish=False,
        updating="deferred",
        vectorized=True,
        init=_init(pop, obj.dim, seed),
        tol=0.0,
        atol=0.0,
    )


def _cma(obj: _Objective, budget: int, seed: int):
    """CMA-ES (the ``cma`` package): ``x0 = 0``, ``σ0 = 0.3``, the box as its bounds, seed
    ``seed + 1`` (cma reads 0 as "unseeded"), cma's default population (9 in 7-D), as many
    generations as fit in the budget."""
    import cma

    es = cma.CMAEvolutionStrategy(np.zeros(obj.dim), 0.3, {"bounds": [-1.0, 1.0], "seed": seed + 1, "verbose": -9})
    while not es.stop() and obj.n + es.popsize <= budget:
        X = np.asarray(es.ask())
        es.tell(list(X), obj(X.T).tolist())


def _fill(obj: _Objective, budget: int, seed: int):
    """The rest of the budget (what no whole generation fits in) as uniform draws."""
    rest = budget - obj.n
    if rest > 0:
        X = np.random.default_rng([seed, obj.n]).uniform(-1.0, 1.0, size=(rest, obj.dim))
        for a in range(0, rest, 64):
            obj(X[a : a + 64].T)


def _random(obj: _Objective, budget: int, seed: int):
    X = np.random.default_rng(seed).uniform(-1.0, 1.0, size=(budget, obj.dim))
    for a in range(0, budget, 64):
        obj(X[a : a + 64].T)


def random_search(
    scenario, strategy=None, spec="visible", budget=200, seed=0, engine="sampled", box_sigmas=3.0, uncertainty=False
) -> Falsification:
    """The baseline: ``budget`` uniform points of the same box, the least robust kept."""
    return falsify(scenario, strategy, spec, budget, seed, engine, box_sigmas, uncertainty, method="random")


def _init(pop: int, dim: int, seed: int) -> np.ndarray:
    """The initial population: a seeded Latin hypercube of ``pop`` points in the box."""
    from scipy.stats import qmc

    return 2.0 * qmc.LatinHypercube(d=dim, seed=np.random.default_rng(seed)).random(pop) - 1.0


def worst_scenario(f: Falsification):
    """The scenario of the worst start, as a file would hold it: the strategy and the engine
    set to the falsified ones (so ``simulate`` and ``ebvs check`` run it where it was found,
    with their default options) and the description saying where it came from."""
    sc = f.scenario
    text = (
        f"Falsified start of {sc.name} for spec {f.spec.name} with {f.strategy} on the {f.engine} engine "
        f"({f.method}, {f.evaluations} runs): robustness {f.robustness!r}."
    )
    return sc.replace(strategy=f.strategy, engine=f.engine, description=text)

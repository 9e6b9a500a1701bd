"""`modelgen tune ROBOT --manoeuvre M --ff METHOD`: the feedforward's parameters that
minimise the closed-loop tip error, subject to stable zero dynamics (docs/sweeps.md).

Objective: the closed-loop L2 norm of the tip position error over the manoeuvre,
J = sqrt(integral of |p_tip(t) - p_d(t)|^2 dt) over the tip's x, y (m s^1/2; the angle of
an angle output, rad s^1/2): the `cl_L2_tip` column of a sweep, the PD loop around the
simulated plant with the feedforward in front.

Constraint: for the modified-tip inverse, A~_mu (docs/theory.md section 3.3) must be
Hurwitz at every checked configuration along the path (`simulate.check_zero_dynamics`);
a trial that violates it, or whose run fails (a runtime status, a diverging loop), is
infeasible. Optuna's TPE sampler is told so through its constraint function (value
+1 for infeasible, -1 feasible), so it models the feasible region instead of sampling
into the unstable one again, and the trial gets the penalty value `PENALTY`.

The optimiser is Optuna's TPE (seeded; multivariate, with the constant liar for the
trials of a batch still running), driven ask/tell: each batch of `batch` trials is
asked, evaluated on the same Dask workers as `sweep` (one task per trial, through
sweep.run_chunk) and told. The thesis' hand-chosen values (the registry defaults,
modelgen/native/feedforward.py) are the first trial, so the result is never worse than
them; they are reported side by side.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field


from modelgen.description.inputs import RENAMED, RUN_INPUTS
from modelgen.native.feedforward import METHODS, PARAMS

PENALTY = 1e3           # objective of an infeasible trial (m s^1/2)

# search ranges (inside the registry's ranges): (lo, hi, log scale), from the run-input
# table (modelgen/description/inputs.py)
SEARCH = {n: RUN_INPUTS[n].search for n in PARAMS if RUN_INPUTS[n].search}
DEFAULT_TUNED = {"modified-tip": ("mu", "lambda", "damping"),
                 "inner-outer": ("lambda", "damping", "sigma_min")}
OBJECTIVE = ("closed-loop L2 tip error J = sqrt(int |p_tip - p_d|^2 dt) over the tip "
             "position (x, y) [m s^1/2]")


def unit(robot) -> str:
    """The unit of the tip error: m for an output with a tip position (x, y), rad for
    an angle output."""
    from modelgen.description.outputs import OUTPUTS
    return "m" if OUTPUTS[robot.output].has_path else "rad"


def objective(robot) -> str:
    if unit(robot) == "m":
        return OBJECTIVE
    return ("closed-loop L2 tip error J = sqrt(int |e|^2 dt) over the output angle "
            "[rad s^1/2]")


@dataclass
class Problem:
    robot_ref: str
    robot_path: str
    robot: object
    manoeuvre: str
    manoeuvre_path: str
    ff: str
    names: tuple
    bounds: dict                 # name -> (lo, hi, log)
    fixed: dict = field(default_factory=dict)   # other inputs of every trial (kp, kd, ...)


def problem(robot_ref: str, robot_path: str, robot, manoeuvre: str, ff: str,
            params=None, bounds=None, fixed=None) -> Problem:
    """Check everything before any trial runs; ValueError names the option."""
    import os

    from modelgen.studies import manoeuvres
    if ff not in METHODS:
        raise ValueError(f"--ff: unknown feedforward {ff!r} (choose from {', '.join(METHODS)})")
    m = METHODS[ff]
    if not m.params:
        raise ValueError(f"--ff {ff}: the {ff} inverse has no parameters to tune")
    if not params and not any(p in SEARCH for p in m.params):
        raise ValueError(f"--ff {ff}: the {ff} feedforward is itself an optimisation (its "
                         "parameters set up its own solver: horizon, windows, weights); "
                         f"tune has no search ranges for them (tunable: "
                         f"{', '.join(SEARCH)})")
    names = tuple(params) if params else tuple(p for p in DEFAULT_TUNED.get(ff, m.params)
                                               if p in m.params)
    for n in names:
        if n in RENAMED:
            raise ValueError(f"--params {n}: renamed {RENAMED[n]} (docs/architecture.md, "
                             "one spelling per concept)")
        if n not in PARAMS:
            raise ValueError(f"--params: unknown parameter {n!r} (the {ff} feedforward has "
                             f"{', '.join(m.params)})")
        if n not in m.params:
            why = m.why_not.get(n, f"it is not a parameter of the {ff} feedforward")
            raise ValueError(f"--params {n}: does not apply to --ff {ff}: {why}")
        if n not in SEARCH:
            raise ValueError(f"--params {n}: tune has no search range for it (it sets up "
                             f"the {ff} solver; tunable: {', '.join(SEARCH)})")
    if len(set(names)) != len(names):
        raise ValueError(f"--params: {' '.join(names)} names a parameter twice")
    if "zeta" in names and "damping" in names:
        raise ValueError("--params: zeta and damping are two choices of the elastic "
                         "damping; tune one of them")
    if robot.n_elastic == 0:
        bad = [n for n in names if n in ("mu", "damping", "zeta")]
        if bad:
            raise ValueError(f"--params {' '.join(bad)}: {robot.name} has no elastic "
                             "coordinates")
    b = {n: SEARCH[n] for n in names}
    seen = set()
    for text in bounds or ():
        try:
            n, rng = text.split("=")
            lo, hi = (float(v) for v in rng.split(":"))
        except ValueError:
            raise ValueError(f"--bounds {text!r}: write NAME=LO:HI, e.g. mu=0.2:0.95") from None
        if n in RENAMED:
            raise ValueError(f"--bounds {text!r}: {n} is renamed {RENAMED[n]} "
                             "(docs/architecture.md, one spelling per concept)")
        if n not in b:
            raise ValueError(f"--bounds {text!r}: {n} is not tuned (tuned: {', '.join(names)})")
        if n in seen:
            raise ValueError(f"--bounds {text!r}: a second range for {n} (give one)")
        seen.add(n)
        for v in (lo, hi):
            PARAMS[n].check(v)
        if not lo < hi:
            raise ValueError(f"--bounds {text!r}: needs LO < HI")
        log = b[n][2] and lo > 0
        b[n] = (lo, hi, log)
    if manoeuvre not in manoeuvres.MANOEUVRES and not os.path.isfile(manoeuvre):
        raise ValueError(f"--manoeuvre {manoeuvre}: not a bundled manoeuvre "
                         f"({', '.join(manoeuvres.MANOEUVRES)}) nor a CSV file")
    if manoeuvre in manoeuvres.MANOEUVRES and manoeuvres.MANOEUVRES[manoeuvre].n_out != robot.n_out:
        raise ValueError(f"--manoeuvre {manoeuvre}: has "
                         f"{manoeuvres.MANOEUVRES[manoeuvre].n_out} output coordinate(s), "
                         f"{robot.name} has {robot.n_out}")
    from modelgen.studies.simulate import Settings, _trajectory, gains
    if manoeuvre not in manoeuvres.MANOEUVRES:     # a CSV: checked as `simulate` does
        try:
            _trajectory(robot, manoeuvre, Settings().Ts)
        except ValueError as e:
            raise ValueError(f"--manoeuvre {manoeuvre}: {e}") from None
    fixed = dict(fixed or {})
    gains(robot, Settings(kp=fixed.get("kp"), kd=fixed.get("kd")))   # refused early
    return Problem(robot_ref, robot_path, robot, manoeuvre, manoeuvre, ff, names, b, fixed)


def _layout(pb: Problem):
    from modelgen.description.outputs import OUTPUTS
    from modelgen.native.build import source_digest
    from modelgen.studies.sweep import Layout
    o = OUTPUTS[pb.robot.output]
    return Layout(tuple(o.labels), pb.robot.n_joints,
                  {pb.robot_ref: tuple(range(2)) if o.has_path else tuple(range(o.size))},
                  source_digest())


def _point(pb: Problem, number: int, values: dict) -> dict:
    p = {"robot": pb.robot_ref, "robot_path": pb.robot_path, "manoeuvre": pb.manoeuvre,
         "manoeuvre_path": pb.manoeuvre_path, "ff": pb.ff, "point": number,
         "seed": max(number, 0)}           # the defaults' own run is number -1
    p.update(pb.fixed)
    p.update(values)
    return p


@dataclass
class Outcome:
    problem: Problem
    trials: list                 # rows (sweep.run_point) with the trial's values
    best: dict                   # the best feasible row
    default: dict                # the row of the registry defaults
    seconds: float
    sampler: str
    batch: int


def tune(pb: Problem, trials: int = 40, batch: int = 4, seed: int = 0, scheduler=None,
         workers: int = 2, progress=None) -> Outcome:
    import optuna

    from modelgen.studies import sweep
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    lay = _layout(pb)
    # constraints: Trial.set_constraint where Optuna has it (5.0 on), else the sampler's
    # constraints_func reading the same value from a user attribute
    new_api = hasattr(optuna.trial.Trial, "set_constraint")
    kw = {} if new_api else {
        "constraints_func": lambda t: (t.user_attrs.get("constraint", 1.0),)}
    sampler = optuna.samplers.TPESampler(
        seed=seed, multivariate=True, constant_liar=True, n_startup_trials=min(10, trials),
        **kw)
    study = optuna.create_study(direction="minimize", sampler=sampler)
    dists = {n: optuna.distributions.FloatDistribution(lo, hi, log=log)
             for n, (lo, hi, log) in pb.bounds.items()}
    defaults = {n: PARAMS[n].default for n in pb.names}
    inside = all(lo <= defaults[n] <= hi for n, (lo, hi, _) in pb.bounds.items())
    if inside:
        study.enqueue_trial(defaults)
    from modelgen.native.runtime import build
    build(pb.robot)                                    # once, before the workers load it
    client = cluster = None
    t0 = time.perf_counter()
    rows = []
    default_row = None
    try:
        if scheduler or workers:
            client, cluster = sweep._client(scheduler, workers)
        if not inside:                                  # the defaults, for the report
            default_row = _evaluate(client, pb, lay, [(-1, defaults)])[0]
            default_row.update(trial=-1, values=dict(defaults))
        done = 0
        while done < trials:
            n = min(batch, trials - done)
            asked = [study.ask(dists) for _ in range(n)]
            got = _evaluate(client, pb, lay, [(t.number, t.params) for t in asked])
            for t, row in zip(asked, got):
                ok = row["status"] == "ok"
                if new_api:
                    t.set_constraint("zero_dynamics", -1.0 if ok else 1.0)
                else:
                    t.set_user_attr("constraint", -1.0 if ok else 1.0)
                t.set_user_attr("status", row["status"])
                study.tell(t, row["cl_L2_tip"] if ok else PENALTY)
                row["trial"] = t.number
                row["values"] = dict(t.params)
                rows.append(row)
                if default_row is None and t.number == 0 and inside:
                    default_row = row
            done += n
            if progress:
                progress.add(n)
    finally:
        sweep.close(client, cluster)
    feasible = [r for r in rows if r["status"] == "ok"]
    if not feasible:
        raise RuntimeError(f"no feasible trial in {trials} (every one had unstable zero "
                           "dynamics or failed): widen --bounds or add damping")
    best = min(feasible, key=lambda r: (r["cl_L2_tip"], r["trial"]))
    return Outcome(pb, rows, best, default_row, time.perf_counter() - t0, "TPE", batch)


def _evaluate(client, pb, lay, trials) -> list[dict]:
    """Rows of (number, values) trials: one task per trial on the cluster, else here."""
    from modelgen.studies import sweep
    pts = [_point(pb, number, values) for number, values in trials]
    if client is None:
        return [sweep.run_chunk(0, [p], lay)[1][0] for p in pts]
    futs = [client.submit(sweep.run_chunk, 0, [p], lay, pure=False, retries=2) for p in pts]
    return [f.result()[1][0] for f in futs]


def _fmt(v) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.4g}"


def report(o: Outcome) -> str:
    pb = o.problem
    counts = {}
    for r in o.trials:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    lines = [f"{pb.robot.name}, manoeuvre {pb.manoeuvre}, feedforward {pb.ff}: "
             f"{len(o.trials)} trials ({o.sampler}, batches of {o.batch}) in {o.seconds:.1f} s",
             f"objective: {objective(pb.robot)}",
             "constraint: " + ("A~_mu Hurwitz at the checked configurations along the path; "
                               if pb.ff == "modified-tip" else "") +
             "the run completes (no runtime status); infeasible trials are penalised "
             f"({PENALTY:g}) and marked for the sampler",
             f"{'parameter':<22}{'search range':>22}{'thesis default':>16}{'tuned':>12}"]
    for n in pb.names:
        lo, hi, log = pb.bounds[n]
        rng = f"[{lo:g}, {hi:g}]{' log' if log else ''}"
        lines.append(f"{PARAMS[n].option.lstrip('-'):<22}{rng:>22}"
                     f"{PARAMS[n].default:>16.4g}{o.best['values'][n]:>12.4g}")
    d, b = o.default, o.best
    u = unit(pb.robot)
    lines.append(f"{'error':<44}{'thesis default':>16}{'tuned':>12}")
    for key, name in (("cl_L2_tip", f"closed-loop L2 tip [{u} s^1/2]  (objective)"),
                      ("cl_Linf_tip", f"closed-loop L_inf tip [{u}]"),
                      ("cl_final_tip", f"closed-loop final tip [{u}]"),
                      ("ff_L2_tip", f"feedforward-alone L2 tip [{u} s^1/2]"),
                      ("cl_tau_peak", "closed-loop peak torque [N m]")):
        dv = d.get(key) if d and d["status"] == "ok" else None
        lines.append(f"{name:<44}{_fmt(dv):>16}{_fmt(b[key]):>12}")
    if d and d["status"] != "ok":
        lines.append(f"  the thesis defaults are infeasible here: {d['message']}")
    elif d and d["cl_L2_tip"] > 0:
        lines.append(f"  tuned / default objective: {b['cl_L2_tip'] / d['cl_L2_tip']:.3f}")
    lines.append("trials: " + ", ".join(f"{n} {s}" for s, n in counts.items()))
    return "\n".join(lines)


def as_json(o: Outcome) -> dict:
    pb = o.problem
    keep = ("trial", "status", "message", "cl_L2_tip", "cl_Linf_tip", "cl_final_tip",
            "ff_L2_tip", "cl_tau_peak")
    clean = lambda v: None if isinstance(v, float) and math.isnan(v) else v
    row = lambda r: None if r is None else {
        **{k: clean(r.get(k)) for k in keep}, "values": {n: r[n] for n in pb.names}}
    return {"robot": pb.robot.name, "manoeuvre": pb.manoeuvre, "ff": pb.ff,
            "objective": objective(pb.robot), "sampler": o.sampler, "batch": o.batch,
            "bounds": {n: list(v) for n, v in pb.bounds.items()},
            "defaults": {n: PARAMS[n].default for n in pb.names},
            "best": row(o.best), "default": row(o.default),
            "trials": [row(r) for r in o.trials], "seconds": o.seconds}

"""Python front end of runtime_c: build it with a generated model, run manoeuvres.

The C does all the work (one mg_simulate call per run, through the feedforward table of
runtime_c/mg_ff.c); this module only compiles, allocates the caller-owned workspace and
shapes the arrays. Methods and their parameters come from `modelgen.native.feedforward`.
"""
from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from modelgen.description.spec import Robot
from modelgen.native import feedforward as ffreg
from modelgen.native.build import build_with_runtime
from modelgen.native.cabi import (LoopParams, StatusError, WorkSize, _Model, ptr,
                                  status_names)

SOURCES = ffreg.SOURCES + ("mg_loop.c", "mg_sim.c", "mg_replay.c", "mg_eigbatch.c", "mg_batch.c")

_P = ctypes.POINTER(ctypes.c_double)


class RuntimeError_(StatusError):
    """A runtime call returned a non-zero mg_status (the name comes from the C)."""


class PlantLoopError(RuntimeError_):
    """mg_simulate failed in the PD loop's plant step (the feedforward's sample before it
    succeeded): the closed loop, not the inverse, diverged or became singular."""

    def __init__(self, lib, ff: str, name: str, status: int, done: int, Ts: float, plant):
        super().__init__(lib, f"{ff} simulation of {name}", status, done)
        _, bw, delay = plant_effects(plant)
        drive = []
        if bw > 0:
            drive.append(f"[actuator] bandwidth = {bw:g} rad/s")
        if delay:
            drive.append(f"delay = {delay}")
        cause = (f"the PD gains are likely too high for the drive ({', '.join(drive)}): "
                 "lower --kd/--kp or raise the bandwidth; docs/runtime.md \"Friction, "
                 "drive lag and delay\" states the stability limit" if drive else
                 "the PD gains are likely too high for the sample time (K_d T_s (M^-1)_jj "
                 "must stay below 2; docs/runtime.md \"Friction, drive lag and delay\")")
        self.args = (f"{ff} simulation of {name}: the closed-loop plant diverged or became "
                     f"singular at sample {done} (t = {done * Ts:.6g} s; "
                     f"{status_names(lib).get(status, 'unknown status')}, status {status}) "
                     f"while the feedforward's sample succeeded; {cause}",)


def build(robot: Robot, extra=("-O2",)) -> Path:
    """Shared library of runtime_c + the robot's generated C (cached). The emitter (and
    with it the symbolic derivation and its sympy/CasADi imports) is imported only when
    the cache misses: a warm run loads the cached library without them."""
    def render():
        from modelgen.emit import planar as emit_planar
        return emit_planar.render(robot)
    return build_with_runtime(render, robot.cname, SOURCES,
                              "the runtime", extra, key=repr(robot))


def cached(robot: Robot, extra=("-O2",)) -> bool:
    """Whether `build(robot)` would load a cached library (nothing to generate or compile)."""
    return build_with_runtime(None, robot.cname, SOURCES, "the runtime", extra,
                              key=repr(robot), cached_only=True) is not None


def plant_effects(robot) -> tuple[np.ndarray | None, float, int]:
    """The plant effects of a description as mg_loop_params takes them (mg_loop.h):
    MG_LOOP_FRICTION values per joint (viscous, coulomb, stribeck, stribeck_velocity,
    velocity) or None when no body has `friction`, the [actuator] bandwidth and delay."""
    bodies = getattr(robot, "bodies", ())
    fr = None
    if any(getattr(b, "friction", None) is not None for b in bodies):
        fr = np.zeros((len(bodies), 5))
        for j, b in enumerate(bodies):
            f = b.friction
            if f is not None:
                fr[j] = (f.viscous, f.coulomb, f.coulomb if f.stribeck is None else f.stribeck,
                         f.stribeck_velocity, f.velocity)
            else:
                fr[j] = (0.0, 0.0, 0.0, 1.0, 1.0)   # no friction on this joint
        fr = np.ascontiguousarray(fr.ravel())
    act = getattr(robot, "actuator", None)
    return fr, float(act.bandwidth) if act else 0.0, int(act.delay) if act else 0


def loop_params(plant, Kp, Kd, Ts, tau_max, quantum, noise, seed):
    """mg_loop_params with the plant description's friction and drive; returns it with
    the friction array it points into (keep it alive for the call)."""
    fr, bw, delay = plant_effects(plant)
    lp = LoopParams(ptr(Kp), ptr(Kd), Ts, tau_max, quantum, noise, _seed(seed),
                    ptr(fr) if fr is not None else ctypes.cast(None, _P), bw, delay)
    return lp, fr


def _seed(seed) -> int:
    """A noise seed as mg_loop_params takes it (uint64_t), refused rather than wrapped."""
    s = int(seed)
    if s != seed or not 0 <= s < 2**64:
        raise ValueError(f"seed must be an integer in 0 ... 2**64 - 1, got {seed!r}")
    return s


class Runtime:
    def __init__(self, robot: Robot):
        self.robot = robot
        self.path = build(robot)
        self.lib = ctypes.CDLL(str(self.path))
        self.model = _Model.in_dll(self.lib, f"{robot.cname}_model")
        L = self.lib
        L.mg_sim_work_size.restype = WorkSize
        L.mg_sim_work_size.argtypes = [ctypes.c_void_p]
        L.mg_ff_find.restype = ctypes.c_void_p
        L.mg_ff_find.argtypes = [ctypes.c_char_p]
        L.mg_ff_count.restype = ctypes.c_int
        L.mg_ff_method_at.restype = ctypes.POINTER(ctypes.c_char_p)  # first field: name
        L.mg_ff_method_at.argtypes = [ctypes.c_int]
        L.mg_damping.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                                 ctypes.c_double, _P, _P, ctypes.c_size_t]
        L.mg_simulate.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                                  ctypes.c_void_p, _P, ctypes.c_long, _P, _P, _P, _P, _P, _P,
                                  _P, _P, _P, _P, ctypes.POINTER(ctypes.c_long), _P,
                                  ctypes.c_size_t, ctypes.POINTER(ctypes.c_longlong),
                                  ctypes.c_size_t]
        L.mg_sim_plant_work_size.restype = WorkSize
        L.mg_sim_plant_work_size.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        L.mg_simulate_plant.argtypes = [ctypes.c_void_p] + L.mg_simulate.argtypes
        L.mg_eigenvalues_batch.argtypes = [ctypes.c_long, ctypes.c_int, _P, _P, _P,
                                           ctypes.POINTER(ctypes.c_int), _P, ctypes.c_size_t]
        self._plants = {}

    def equilibrium(self, theta) -> tuple[np.ndarray, np.ndarray, int]:
        """The C runtime's static equilibrium (mg_equil.h): (q, tau, Newton steps);
        a non-zero status raises RuntimeError_ with its name."""
        L, r = self.lib, self.robot
        if not hasattr(self, "_eq_ws"):
            L.mg_equilibrium_work_size.restype = WorkSize
            L.mg_equilibrium_work_size.argtypes = [ctypes.c_void_p]
            L.mg_equilibrium.argtypes = [ctypes.c_void_p, _P, _P, _P,
                                         ctypes.POINTER(ctypes.c_int), _P, ctypes.c_size_t,
                                         ctypes.POINTER(ctypes.c_longlong), ctypes.c_size_t]
            self._eq_ws = L.mg_equilibrium_work_size(ctypes.byref(self.model))
        ws = self._eq_ws
        th = np.ascontiguousarray(theta, dtype=float)
        q, tau = np.zeros(r.n_q), np.zeros(r.n_joints)
        rw, iw = np.zeros(max(ws.n_real, 1)), np.zeros(max(ws.n_int, 1), dtype=np.int64)
        it = ctypes.c_int(0)
        st = L.mg_equilibrium(ctypes.byref(self.model), ptr(th), ptr(q), ptr(tau),
                              ctypes.byref(it), ptr(rw), ws.n_real,
                              iw.ctypes.data_as(ctypes.POINTER(ctypes.c_longlong)),
                              ws.n_int)
        if st:
            raise RuntimeError_(L, "mg_equilibrium", st)
        return q, tau, it.value

    def damping(self, d: float, zeta: float, joint_damping: float) -> np.ndarray:
        """The feedforward damping D_ff (n_q x n_q) by the runtime's mg_damping (the
        formula of docs/runtime.md; modelgen.planar.bodies.damping is its Python
        counterpart), without the symbolic layers."""
        n = self.robot.n_q
        D = np.zeros((n, n), order="F")
        w = np.zeros(2 * n * n + n)
        st = self.lib.mg_damping(ctypes.addressof(self.model), float(d), float(zeta),
                                 float(joint_damping), ptr(D), ptr(w), w.size)
        if st:
            raise RuntimeError_(self.lib, "mg_damping", st)
        return np.array(D)

    def rest_terms(self, thetas):
        """M (B x n x n) and J (B x n_out x n) at rest, q = (theta, 0), for a batch of joint
        angles (B x N), by the compiled model (one mg_eval_batch call each)."""
        from modelgen.native.cabi import CModel
        cm = self.__dict__.get("_cmodel")
        if cm is None:
            cm = self._cmodel = CModel(self.path, self.robot)
        th = np.atleast_2d(np.asarray(thetas, float))
        Q = np.zeros((th.shape[0], self.robot.n_q))
        Q[:, :self.robot.n_joints] = th
        return cm.batch("mass", Q), cm.batch("jac", Q), cm.K

    def eigenvalues_batch(self, A: np.ndarray):
        """Eigenvalues of a stack of real square matrices A (B x n x n) by the C
        runtime's Hessenberg + Francis QR (mg_eigbatch.h): (complex B x n, status B);
        a row whose status is non-zero is NaN."""
        A = np.ascontiguousarray(A, dtype=float)
        B, n = A.shape[0], A.shape[1]
        # C reads each matrix column-major, i.e. A^T: the same eigenvalues
        wr, wi = np.full((B, n), np.nan), np.full((B, n), np.nan)
        status = np.zeros(B, dtype=np.intc)
        work = np.zeros(n * n + n)
        st = self.lib.mg_eigenvalues_batch(B, n, ptr(A), ptr(wr), ptr(wi),
                                           status.ctypes.data_as(ctypes.POINTER(ctypes.c_int)),
                                           ptr(work), work.size)
        if st:
            raise RuntimeError_(self.lib, "mg_eigenvalues_batch", st)
        return wr + 1j * wi, status

    def plant_model(self, plant: Robot):
        """The descriptor of `plant` (another description of the same robot: plant/model
        mismatch), from its own library: built under the name <plant>-plant so that its
        symbols never meet the nominal model's, and kept loaded with this Runtime."""
        key = repr(plant)
        if key not in self._plants:
            from dataclasses import replace
            if plant.n_joints != self.robot.n_joints or plant.n_out != self.robot.n_out:
                raise ValueError(f"plant {plant.name}: {plant.n_joints} joints and "
                                 f"{plant.n_out} outputs, the model {self.robot.n_joints} "
                                 f"and {self.robot.n_out}")
            r = self.robot
            same_but_EI = replace(r, bodies=tuple(
                replace(b, arm=replace(b.arm, EI=p.arm.EI)) if b.arm and p.arm else b
                for b, p in zip(r.bodies, plant.bodies)))
            if same_but_EI == plant:
                # only the stiffness differs: EI enters K (and D through the damping)
                # alone, never M, h or the kinematics, so the plant is this model's
                # descriptor with the plant's K and D (as its own build would write them)
                from modelgen.planar.chain import derive
                dv = derive(plant)
                K, D = (np.ascontiguousarray(np.asarray(a, float).flatten(order="F"))
                        for a in (dv.K, dv.D))
                desc = _Model.from_buffer_copy(self.model)
                desc.K, desc.D = ptr(K), ptr(D)
                self._plants[key] = ((K, D), desc)
                return desc
            renamed = replace(plant, name=plant.name + "-plant")
            lib = ctypes.CDLL(str(build(renamed)))
            self._plants[key] = (lib, _Model.in_dll(lib, f"{renamed.cname}_model"))
        return self._plants[key][1]

    @property
    def _mref(self):
        return ctypes.byref(self.model)

    def methods(self) -> list[str]:
        """The rows of the C feedforward table, by name."""
        return [self.lib.mg_ff_method_at(i)[0].decode() for i in range(self.lib.mg_ff_count())]

    def statuses(self) -> dict[int, str]:
        return status_names(self.lib)

    def damping(self, d=0.0, zeta=0.0, joint_damping=0.0) -> np.ndarray:
        n = self.robot.n_q
        D = np.zeros(n * n)
        w = np.zeros(2 * n * n + n)
        st = self.lib.mg_damping(self._mref, d, zeta, joint_damping, ptr(D), ptr(w), w.size)
        if st:
            raise RuntimeError_(self.lib, "mg_damping", st)
        return D.reshape((n, n), order="F")

    def normals(self, seed: int, n: int) -> np.ndarray:
        """The first n standard normals of the encoder-noise stream of `seed`
        (mg_rng_normals, mg_loop.h): a loop with noise sigma adds sigma times these,
        joint by joint, tick by tick."""
        L = self.lib
        L.mg_rng_normals.restype = ctypes.c_int
        L.mg_rng_normals.argtypes = [ctypes.c_uint64, _P, ctypes.c_long]
        out = np.zeros(max(int(n), 0))
        st = L.mg_rng_normals(int(seed), ptr(out), int(n))
        if st:
            raise RuntimeError_(self.lib, "mg_rng_normals", st)
        return out

    def simulate(self, samples, ff=ffreg.DEFAULT, theta0=None, params=None, Ts=1e-3,
                 Kp=None, Kd=None, tau_max=0.0, quantum=0.0, loop=True, theta_star=None,
                 plant: Robot | None = None, noise=0.0, seed=0):
        """Run a manoeuvre; samples = (p_d, pd_d, pdd_d), each K x n_out. With `plant`
        (a Robot, see plant_model) the loop's plant is that description's model while the
        feedforward keeps this one's (mg_simulate_plant); q is then K x plant.n_q.

        ff is a row of the C table (feedforward.METHODS[...].c_name(model), e.g.
        "modified-tip-modal"); params maps parameter names (feedforward.PARAMS: mu,
        lambda_, d, zeta, joint_damping, sigma_min, delta) to values, defaults for the
        rest; theta_star (modal rows) defaults to theta0. noise: standard deviation of
        the encoder angle noise [rad] (0: none), drawn from the stream of `seed`
        (mg_loop.h; 0 <= seed < 2**64)."""
        r = self.robot
        p_d, pd_d, pdd_d = (np.ascontiguousarray(np.asarray(a, float)) for a in samples)
        K = p_d.shape[0]
        N, no, n = r.n_joints, r.n_out, r.n_q
        if theta0 is None:
            raise ValueError("theta0 (start joint angles) is required")
        th0 = np.ascontiguousarray(np.asarray(theta0, float))
        method = self.lib.mg_ff_find(ff.encode())
        if not method:
            raise ValueError(f"no feedforward {ff!r} in the C table (it has "
                             f"{', '.join(self.methods())})")
        fa, keep = ffreg.c_args(params or {}, Ts, theta_star)
        out = {k: np.zeros((K, w)) for k, w in (("tau_ff", N), ("theta_d", N),
                                                  ("thetad_d", N), ("p_ff", no))}
        out["p_ff"][:] = np.nan   # a row is written only by the sample's successful step
        lp = None
        if loop:
            Kp = np.ascontiguousarray(np.asarray(Kp, float))
            Kd = np.ascontiguousarray(np.asarray(Kd, float))
            lp, fr = loop_params(plant or r, Kp, Kd, Ts, tau_max, quantum, noise, seed)
            pm = None if plant is None else ctypes.byref(self.plant_model(plant))
            out.update(tau=np.zeros((K, N)), p_tip=np.zeros((K, no)),
                       q=np.zeros((K, n if plant is None else plant.n_q)))
        if loop and plant is not None:
            ws = self.lib.mg_sim_plant_work_size(self._mref, pm)
        else:
            ws = self.lib.mg_sim_work_size(self._mref)
        rw = np.zeros(ws.n_real)
        iw = (ctypes.c_longlong * max(ws.n_int, 1))()
        done = ctypes.c_long(0)
        nul = ctypes.cast(None, _P)
        call = self.lib.mg_simulate
        if loop and plant is not None:
            call = lambda *a: self.lib.mg_simulate_plant(a[0], pm, *a[1:])  # noqa: E731
        st = call(
            self._mref, method, ctypes.byref(fa), ctypes.byref(lp) if lp else None,
            ptr(th0), K, ptr(p_d), ptr(pd_d), ptr(pdd_d), ptr(out["tau_ff"]),
            ptr(out["theta_d"]), ptr(out["thetad_d"]), ptr(out["p_ff"]),
            ptr(out["tau"]) if loop else nul, ptr(out["p_tip"]) if loop else nul,
            ptr(out["q"]) if loop else nul, ctypes.byref(done), ptr(rw), ws.n_real, iw,
            ws.n_int)
        del keep
        if st:
            k = done.value
            if loop and k < K and np.isfinite(out["p_ff"][k]).all():
                # the feedforward writes its row only on success (mg_sim.c): it is the
                # loop's plant step that failed at this sample
                raise PlantLoopError(self.lib, ff, r.name, st, k, Ts, plant or r)
            raise RuntimeError_(self.lib, f"{ff} simulation of {r.name}", st, k)
        return out

    def replay(self, tau_ff, theta_d, thetad_d, theta0, Ts=1e-3, Kp=None, Kd=None,
               tau_max=0.0, quantum=0.0, plant: Robot | None = None, noise=0.0, seed=0):
        """A precomputed feedforward (K x N each: tau_ff, theta_d, thetad_d; e.g. the
        optimal one) through the PD loop around the plant (runtime_c/mg_replay.c, the
        same mg_loop as simulate). Kp = Kd = 0 (the default): the feedforward alone
        applied to the plant; noise, seed as in simulate. Returns tau, p_tip, q (K rows
        each)."""
        r = self.robot
        N = r.n_joints
        tf, td, tdd = (np.ascontiguousarray(np.asarray(a, float)) for a in
                       (tau_ff, theta_d, thetad_d))
        K = tf.shape[0]
        if any(a.shape != (K, N) for a in (tf, td, tdd)):
            raise ValueError(f"replay: tau_ff, theta_d, thetad_d must be {K} x {N}")
        pm = self.model if plant is None else self.plant_model(plant)
        n = pm.n_q
        Kp = np.ascontiguousarray(np.zeros(N) if Kp is None else np.asarray(Kp, float))
        Kd = np.ascontiguousarray(np.zeros(N) if Kd is None else np.asarray(Kd, float))
        lp, fr = loop_params(plant or r, Kp, Kd, Ts, tau_max, quantum, noise, seed)
        th0 = np.ascontiguousarray(np.asarray(theta0, float))
        L = self.lib
        L.mg_replay_work_size.restype = WorkSize
        L.mg_replay_work_size.argtypes = [ctypes.c_void_p]
        L.mg_replay.argtypes = [ctypes.c_void_p, ctypes.c_void_p, _P, ctypes.c_long, _P, _P,
                                _P, _P, _P, _P, ctypes.POINTER(ctypes.c_long), _P,
                                ctypes.c_size_t, ctypes.POINTER(ctypes.c_longlong),
                                ctypes.c_size_t]
        ws = L.mg_replay_work_size(ctypes.byref(pm))
        rw = np.zeros(ws.n_real)
        iw = (ctypes.c_longlong * max(ws.n_int, 1))()
        out = {"tau": np.zeros((K, N)), "p_tip": np.zeros((K, r.n_out)), "q": np.zeros((K, n))}
        done = ctypes.c_long(0)
        st = L.mg_replay(ctypes.byref(pm), ctypes.byref(lp), ptr(th0), K, ptr(tf), ptr(td),
                         ptr(tdd), ptr(out["tau"]), ptr(out["p_tip"]), ptr(out["q"]),
                         ctypes.byref(done), ptr(rw), ws.n_real, iw, ws.n_int)
        if st:
            raise RuntimeError_(self.lib, f"replay through the plant of {r.name}", st,
                                done.value)
        return out

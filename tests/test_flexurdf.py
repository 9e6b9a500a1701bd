"""Three-dimensional arms with flexible links: the URDF + TOML
description (modelgen.description.flexurdf) and the assumed-mode model
(modelgen.spatial.flexible), against Pinocchio, the rigid URDF model, exact beam
formulas and finite differences."""
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from modelgen.description import flexurdf, formats, urdf
from modelgen.description.spec import SpecError
from modelgen.spatial import flexfunctions as ff
from modelgen.spatial import flexible as fx
from modelgen.spatial import model as rigid_model

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "examples" / "flexarm" / "arm.toml"

# one revolute joint (about z) carrying a beam; the end frame at the beam's end
CANTILEVER = """<robot name="cant">
  <link name="base"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="beam"/>
    <origin xyz="0 0 0.1" rpy="0.3 -0.2 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="beam"><inertial><mass value="1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="tipj" type="fixed"><parent link="beam"/><child link="tip"/>
    <origin xyz="{tip}" rpy="0 0 0"/></joint>
  <link name="tip"/>
</robot>"""


def _write(tmp_path, toml, urdf_text=None, name="arm.toml"):
    if urdf_text is not None:
        (tmp_path / "arm.urdf").write_text(urdf_text)
    p = tmp_path / name
    p.write_text(toml)
    return p


def _beam_toml(axis="[1, 0, 0]", length=0.8, extra="", modes="{ bending = 2, torsion = 1 }",
               EI="[300.0, 700.0]", GJ="GJ = 150.0", gravity=""):
    return f"""urdf = "arm.urdf"
end = "tip"
{gravity}
[[flexible]]
link = "beam"
axis = {axis}
length = {length}
EI = {EI}
{GJ}
mass_per_length = 0.9
polar_inertia = 2e-3
modes = {modes}
{extra}
"""


def _cantilever(tmp_path, axis=(1.0, 0.0, 0.0), length=0.8, **kw):
    a = np.array(axis, float)
    tip = length * a / np.linalg.norm(a)
    p = _write(tmp_path, _beam_toml(axis=list(axis), length=length, **kw),
               CANTILEVER.format(tip=" ".join(repr(float(v)) for v in tip)))
    return flexurdf.load(p)


# ------------------------------------------------------------------ the description

def test_example_is_claimed_and_read():
    assert formats.find(str(EXAMPLE)).name == "flexible-urdf"
    # the bundled planar TOML descriptions stay with the planar format
    assert formats.find("single-link").name == "toml"
    arm = flexurdf.load(EXAMPLE)
    assert arm.n_joints == 6 and arm.n_modes == 5
    assert arm.gravity == (0.0, 0.0, -9.81)
    assert any("URDF inertial is ignored" in n for n in arm.notes)
    assert any("EA is read but not used" in n for n in arm.notes)


@pytest.mark.parametrize("change, key, words", [
    ({"axis": "[0, 0, 0]"}, "flexible[0].axis", "zero vector"),
    ({"GJ": ""}, "flexible[0].GJ", "missing required field"),
    ({"EI": "[300.0]"}, "flexible[0].EI", "2 numbers"),
    ({"EI": "[300.0, 0.0]"}, "flexible[0].EI", "> 0"),
    ({"length": 0.5}, "flexible[0].length", "length * axis"),
    ({"extra": "stifness = 3"}, "flexible[0].stifness", "unknown key"),
    ({"modes": "{ bending = 2, twist = 1 }"}, "flexible[0].modes.twist", "unknown key"),
    ({"extra": 'basis = "spline"'}, "flexible[0].basis", "polynomial, eigen"),
    ({"gravity": "[gravity]\ng = 9.81\ndirection = [0, 0, 0]"}, "gravity.direction",
     "zero vector"),
])
def test_bad_input_names_file_and_key(tmp_path, change, key, words):
    kw = dict(change)
    tip_len = 0.8
    p = _write(tmp_path, _beam_toml(**kw), CANTILEVER.format(tip=f"{tip_len} 0 0"))
    with pytest.raises(SpecError) as e:
        flexurdf.load(p)
    assert e.value.source == str(p) and e.value.key == key, str(e.value)
    assert words in str(e.value)


def test_child_joint_not_at_the_end_and_base_link(tmp_path):
    two = CANTILEVER.replace('<link name="tip"/>', """<link name="tip"/>
  <joint name="j2" type="revolute"><parent link="tip"/><child link="l2"/>
    <origin xyz="0.1 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="l2"><inertial><mass value="1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>""")
    toml = _beam_toml().replace('end = "tip"', 'end = "l2"')
    p = _write(tmp_path, toml, two.format(tip="0.8 0 0"))
    with pytest.raises(SpecError) as e:
        flexurdf.load(p)
    assert e.value.key == "flexible[0].length" and "j2" in str(e.value)
    p = _write(tmp_path, _beam_toml().replace('link = "beam"', 'link = "base"'),
               CANTILEVER.format(tip="0.8 0 0"))
    with pytest.raises(SpecError) as e:
        flexurdf.load(p)
    assert e.value.key == "flexible[0].link" and "is the base" in str(e.value)
    p = _write(tmp_path, 'urdf = "nope.urdf"\n[[flexible]]\nlink = "beam"\n')
    with pytest.raises(SpecError) as e:
        flexurdf.load(p)
    assert e.value.key == "urdf" and "no such file" in str(e.value)
    p = _write(tmp_path, 'urdf = "arm.urdf"\ncolour = 3\n', CANTILEVER.format(tip="0.8 0 0"))
    with pytest.raises(SpecError) as e:
        flexurdf.load(p)
    assert e.value.key == "colour" and "unknown key" in str(e.value)


def test_commands_refuse_it_with_exit_2(tmp_path):
    """Commands other than modes, generate and check do not take these arms yet: a clear
    refusal, exit 2 (and the file's own errors first, naming the key)."""
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"}
    r = subprocess.run([sys.executable, "-m", "modelgen.cli", "derive", str(EXAMPLE)],
                       capture_output=True, text=True, env=env)
    assert r.returncode == 2, r.stderr
    assert "only `modelgen modes`, `generate` and `check` take it yet" in r.stderr
    p = _write(tmp_path, _beam_toml(axis="[0, 0, 0]"), CANTILEVER.format(tip="0.8 0 0"))
    r = subprocess.run([sys.executable, "-m", "modelgen.cli", "modes", str(p)],
                       capture_output=True, text=True, env=env)
    assert r.returncode == 2 and "flexible[0].axis" in r.stderr, r.stderr


# ------------------------------------------------------------------ the model

def _vee(S):
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


@pytest.fixture(scope="module")
def example_rigid(tmp_path_factory):
    """The example with no modes and the URDF arm of the same mass distribution."""
    d = tmp_path_factory.mktemp("rigid")
    text = EXAMPLE.read_text().replace("modes = { bending = 2, torsion = 1 }",
                                       "modes = { bending = 0, torsion = 0 }")
    (d / "arm.urdf").write_text((EXAMPLE.parent / "arm.urdf").read_text())
    (d / "arm.toml").write_text(text)
    arm = flexurdf.load(d / "arm.toml")
    equiv = fx.equivalent_rigid_urdf(arm, (EXAMPLE.parent / "arm.urdf").read_text())
    return arm, equiv


def test_no_modes_equals_the_rigid_urdf_arm_and_pinocchio(example_rigid):
    pin = pytest.importorskip("pinocchio")
    arm, equiv = example_rigid
    F = fx.functions(arm)
    ra = urdf.loads(equiv, end="tool0", gravity=arm.gravity)
    R = rigid_model.evaluate(ra)
    pm = pin.buildModelFromXML(equiv)
    pd = pm.createData()
    fid = pm.getFrameId("tool0")
    rng = np.random.default_rng(20)
    for _ in range(4):
        q = rng.uniform(-math.pi, math.pi, 6)
        qd = rng.uniform(-2, 2, 6)
        M = np.array(F["mass"](q))
        nle = np.array(F["nle"](q, qd)).ravel()
        p, Rot = (np.array(v) for v in F["fk"](q))
        J = np.array(F["jac"](q))
        # the repository's rigid URDF model
        np.testing.assert_allclose(M, R.mass(q), rtol=0, atol=1e-9 * np.abs(M).max())
        np.testing.assert_allclose(nle, R.nle(q, qd), rtol=0, atol=1e-9 * np.abs(nle).max())
        # Pinocchio
        Mp = pin.crba(pm, pd, q)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        np.testing.assert_allclose(M, Mp, rtol=0, atol=1e-9 * np.abs(M).max())
        np.testing.assert_allclose(nle, pin.nonLinearEffects(pm, pd, q, qd), rtol=0,
                                   atol=1e-9 * np.abs(nle).max())
        pin.framesForwardKinematics(pm, pd, q)
        np.testing.assert_allclose(p.ravel(), pd.oMf[fid].translation, rtol=0, atol=1e-12)
        np.testing.assert_allclose(Rot, pd.oMf[fid].rotation, rtol=0, atol=1e-12)
        Jp = pin.computeFrameJacobian(pm, pd, q, fid, pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(J, Jp, rtol=0, atol=1e-12 * np.abs(Jp).max())
        # the generated slots (Kane's form, spatial.flexfunctions) equal them as well
        S = {g.slot: g.fn for g in ff.functions(arm)}
        np.testing.assert_allclose(np.array(S["mass"](q)), Mp, rtol=0,
                                   atol=1e-9 * np.abs(Mp).max())
        np.testing.assert_allclose(np.array(S["bias"](q, qd)).ravel(),
                                   pin.nonLinearEffects(pm, pd, q, qd), rtol=0,
                                   atol=1e-9 * np.abs(nle).max())
        np.testing.assert_allclose(np.array(S["fk"](q)).ravel(), pd.oMf[fid].translation,
                                   rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.array(S["jac"](q)), Jp[:3], rtol=0,
                                   atol=1e-12 * np.abs(Jp).max())
        tau = rng.uniform(-5, 5, 6)
        a = pin.aba(pm, pd, q, qd, tau)
        np.testing.assert_allclose(np.array(S["fd"](q, qd, tau)).ravel(), a, rtol=0,
                                   atol=1e-9 * np.abs(a).max() * np.linalg.cond(Mp))


def test_with_modes_at_rest_the_joint_block_is_the_rigid_arm(example_rigid):
    """With modes but x_e = 0, xd_e = 0 the joint rows of M and of h + g are the rigid
    arm's (the quadrature of the beam's rigid mass is exact)."""
    arm0, equiv = example_rigid
    arm = flexurdf.load(EXAMPLE)
    F, F0 = fx.functions(arm), fx.functions(arm0)
    rng = np.random.default_rng(3)
    q, qd = rng.uniform(-2, 2, 6), rng.uniform(-1, 1, 6)
    x, xd = np.r_[q, np.zeros(5)], np.r_[qd, np.zeros(5)]
    M = np.array(F["mass"](x))
    np.testing.assert_allclose(M[:6, :6], np.array(F0["mass"](q)), rtol=0, atol=1e-12 * M.max())
    nle = np.array(F["nle"](x, xd)).ravel()
    np.testing.assert_allclose(nle[:6], np.array(F0["nle"](q, qd)).ravel(), rtol=0,
                               atol=1e-12 * np.abs(nle).max())


def _static(arm, wrench):
    """Linear static deflection of the end frame under an end wrench [f; tau] (world)
    with the joint held: K_ee x_e = (J^T W)_e, end motion J_e x_e."""
    import casadi as ca
    d = fx.derive(arm)
    nj = arm.n_joints
    x0 = np.zeros(nj + arm.n_modes)
    J = np.array(ca.Function("J", [d.x], [d.J])(x0))
    xe = np.linalg.solve(d.K[nj:, nj:], (J.T @ wrench)[nj:])
    return J[:, nj:] @ xe, J, np.array(ca.Function("R", [d.x], [d.R])(x0))


@pytest.mark.parametrize("axis", [(1.0, 0.0, 0.0), (0.0, 0.6, 0.8)])
def test_static_cantilever_against_beam_formulas(tmp_path, axis):
    arm = _cantilever(tmp_path, axis=axis)
    b = arm.beams[0]
    L, (EIy, EIz), GJ = b.length, b.EI, b.GJ
    Fr = np.array(b.frame)
    # the beam's axes in the world: the end frame has the link's axes at x = 0
    _, _, RE = _static(arm, np.zeros(6))
    e1, e2, e3 = (RE @ Fr[k] for k in range(3))
    P, T = 3.0, 0.7
    cases = [
        # wrench, expected end displacement, expected end rotation (world vectors)
        (np.r_[P * e2, 0, 0, 0], P * L**3 / (3 * EIy) * e2, P * L**2 / (2 * EIy) * e3),
        (np.r_[P * e3, 0, 0, 0], P * L**3 / (3 * EIz) * e3, -P * L**2 / (2 * EIz) * e2),
        (np.r_[P * e1, 0, 0, 0], 0 * e1, 0 * e1),              # inextensible
        (np.r_[0, 0, 0, T * e1], 0 * e1, T * L / GJ * e1),
        (np.r_[0, 0, 0, T * e3], T * L**2 / (2 * EIy) * e2, T * L / EIy * e3),
        (np.r_[0, 0, 0, T * e2], -T * L**2 / (2 * EIz) * e3, T * L / EIz * e2),
    ]
    for W, du, dth in cases:
        motion, _, _ = _static(arm, W)
        scale = max(np.abs(du).max(), np.abs(dth).max(), 1e-6)
        np.testing.assert_allclose(motion[:3], du, rtol=0, atol=1e-10 * scale)
        np.testing.assert_allclose(motion[3:], dth, rtol=0, atol=1e-10 * scale)


def test_clamped_frequencies_converge_from_above(tmp_path):
    """Locked joint: the first bending frequency in each plane and the first torsion
    frequency against the exact clamped-free values, from above as modes are added."""
    errs = []
    for nb, nt in ((2, 1), (4, 3)):
        arm = _cantilever(tmp_path, modes=f"{{ bending = {nb}, torsion = {nt} }}")
        b = arm.beams[0]
        import casadi as ca
        d = fx.derive(arm)
        M = np.array(ca.Function("M", [d.x], [d.M])(np.zeros(1 + b.n_modes)))[1:, 1:]
        K = d.K[1:, 1:]
        L, mu, Ip = b.length, b.mass_per_length, b.polar_inertia
        beta = 1.8751040687119611
        exact = {"y": beta**2 * math.sqrt(b.EI[0] / (mu * L**4)),
                 "z": beta**2 * math.sqrt(b.EI[1] / (mu * L**4)),
                 "t": math.pi / 2 * math.sqrt(b.GJ / (Ip * L**2))}
        blocks = {"y": slice(0, nb), "z": slice(nb, 2 * nb), "t": slice(2 * nb, 2 * nb + nt)}
        e = {}
        for k, s in blocks.items():
            w = np.sqrt(np.min(np.linalg.eigvals(np.linalg.solve(M[s, s], K[s, s])).real))
            e[k] = w / exact[k] - 1.0
            assert e[k] > -1e-12, (k, e[k])
        errs.append(e)
    for k in ("y", "z", "t"):
        assert errs[1][k] < errs[0][k]
    assert max(errs[1].values()) < 1e-3, errs[1]


def test_bias_and_jacobian_against_finite_differences():
    """bias = C(x, xd) xd with C the Christoffel matrix of M by central differences,
    M-dot - 2C skew-symmetric; J against central differences of fk; gravity against
    differences of the potential."""
    arm = flexurdf.load(EXAMPLE)
    F = fx.functions(arm)
    n = arm.n_joints + arm.n_modes
    rng = np.random.default_rng(7)
    x = np.r_[rng.uniform(-2, 2, 6), rng.uniform(-0.02, 0.02, 5)]
    xd = np.r_[rng.uniform(-1, 1, 6), rng.uniform(-0.3, 0.3, 5)]
    h = 1e-5
    dM = []
    for k in range(n):
        e = np.zeros(n)
        e[k] = h
        dM.append((np.array(F["mass"](x + e)) - np.array(F["mass"](x - e))) / (2 * h))
    dM = np.array(dM)                                 # dM[k] = dM/dx_k
    Mdot = np.einsum("kij,k->ij", dM, xd)
    C = 0.5 * (np.einsum("kij,k->ij", dM, xd) + np.einsum("jik,k->ij", dM, xd)
               - np.einsum("ijk,k->ij", dM, xd))
    bias = np.array(F["bias"](x, xd)).ravel()
    scale = np.abs(Mdot).max() * np.abs(xd).max()
    # central differences: h^2 |M'''| ~ 1e-10 relative, round-off 1e-16/h ~ 1e-11
    np.testing.assert_allclose(C @ xd, bias, rtol=0, atol=1e-7 * scale)
    S = Mdot - 2 * C
    np.testing.assert_allclose(S, -S.T, rtol=0, atol=1e-7 * scale)
    p0, R0 = (np.array(v) for v in F["fk"](x))
    J = np.array(F["jac"](x))
    Jfd = np.zeros((6, n))
    for k in range(n):
        # step scaled by the column (a torsion mode turns the end by ~24 rad per unit):
        # truncation h^2 |J_k|^3 / 6 stays ~1e-10 |J_k|, round-off 1e-16 / h
        hk = 1e-5 / max(1.0, np.abs(J[:, k]).max())
        e = np.zeros(n)
        e[k] = hk
        pp, Rp = (np.array(v) for v in F["fk"](x + e))
        pm, Rm = (np.array(v) for v in F["fk"](x - e))
        Jfd[:3, k] = ((pp - pm) / (2 * hk)).ravel()
        Jfd[3:, k] = _vee((Rp - Rm) / (2 * hk) @ R0.T)
    np.testing.assert_allclose(J, Jfd, rtol=0, atol=1e-8 * np.abs(J).max())
    # gravity: the potential of the lumped elements
    g = np.array(F["gravity_torque"](x)).ravel()
    assert np.abs(g).max() > 1.0
    import casadi as ca
    xs, elems, _, _ = fx.derive_elements(arm)
    V = ca.Function("V", [xs], [sum(-e.m * ca.dot(ca.DM(arm.gravity), e.r) for e in elems)])
    hs = [1e-5 / max(1.0, np.abs(J[:, k]).max()) for k in range(n)]   # as for J
    gfd = np.array([(float(V(x + hs[k] * np.eye(n)[k])) - float(V(x - hs[k] * np.eye(n)[k])))
                    / (2 * hs[k]) for k in range(n)])
    np.testing.assert_allclose(g, gfd, rtol=0, atol=1e-8 * np.abs(g).max())


def test_eigen_basis_is_the_clamped_free_eigenfunctions(tmp_path):
    """The eigen basis: one bending mode per plane and one torsion mode give the exact
    clamped-free frequencies (the quadrature of cosh/sin over 24 Gauss points is exact
    to round-off), the second ones within 1e-9 with two modes; the mass matrix of the
    modes is the identity (mass-orthonormal) and K is diagonal."""
    import casadi as ca
    arm = _cantilever(tmp_path, modes="{ bending = 2, torsion = 2 }",
                      extra='basis = "eigen"')
    b = arm.beams[0]
    d = fx.derive(arm)
    M = np.array(ca.Function("M", [d.x], [d.M])(np.zeros(1 + b.n_modes)))[1:, 1:]
    K = d.K[1:, 1:]
    L, mu, Ip = b.length, b.mass_per_length, b.polar_inertia
    np.testing.assert_allclose(M, np.eye(6), rtol=0, atol=1e-12)
    np.testing.assert_allclose(K, np.diag(np.diag(K)), rtol=0, atol=1e-9 * K.max())
    betas = (1.8751040687119611, 4.6940911329741745)
    for plane, EI in ((0, b.EI[0]), (1, b.EI[1])):
        for i, beta in enumerate(betas):
            w = math.sqrt(K[2 * plane + i, 2 * plane + i])
            assert abs(w / (beta**2 * math.sqrt(EI / (mu * L**4))) - 1) < 1e-9
    for k in (1, 2):
        w = math.sqrt(K[3 + k, 3 + k])
        assert abs(w / ((2 * k - 1) * math.pi / 2 * math.sqrt(b.GJ / (Ip * L**2))) - 1) < 1e-9


def test_energy_is_conserved_in_free_undamped_motion_in_gravity(tmp_path):
    """Two joints, the second one carried by the beam's end, tilted first axis, gravity:
    the total energy 1/2 xd^T M xd + V + 1/2 x^T K x of free undamped motion drifts by
    RK4's truncation only (halving dt divides the drift by > 10); a missing or wrong term in
    bias or gravity_torque would leave an O(1) drift that does not shrink."""
    import casadi as ca
    two = CANTILEVER.replace('<link name="tip"/>', """<link name="tip"/>
  <joint name="j2" type="revolute"><parent link="tip"/><child link="l2"/>
    <origin xyz="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="l2"><inertial><origin xyz="0.1 0.02 -0.03"/><mass value="0.4"/>
    <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.002"/></inertial></link>""")
    toml = _beam_toml(gravity="[gravity]\ng = 9.81\ndirection = [0, 0, -1]").replace(
        'end = "tip"', 'end = "l2"')
    arm = flexurdf.load(_write(tmp_path, toml, two.format(tip="0.8 0 0")))
    F = fx.functions(arm)
    d = fx.derive(arm)
    xs, elems, _, _ = fx.derive_elements(arm)
    V = ca.Function("V", [xs], [sum(-e.m * ca.dot(ca.DM(arm.gravity), e.r) for e in elems)])
    K = d.K
    n = 2 + arm.n_modes

    def f(z):
        x, xd = z[:n], z[n:]
        rhs = -np.array(F["nle"](x, xd)).ravel() - K @ x
        return np.r_[xd, np.linalg.solve(np.array(F["mass"](x)), rhs)]

    def energy(z):
        x, xd = z[:n], z[n:]
        return 0.5 * xd @ np.array(F["mass"](x)) @ xd + float(V(x)) + 0.5 * x @ K @ x

    z0 = np.r_[0.4, -0.7, 0.01, -0.005, 0.008, 0.004, 0.02, 1.5, -2.0, 0.3, 0.2, -0.4, 0.1,
               1.0]
    drift = []
    for dt in (1e-4, 5e-5):
        z = z0.copy()
        E0 = energy(z)
        for _ in range(int(round(0.02 / dt))):
            k1 = f(z)
            k2 = f(z + 0.5 * dt * k1)
            k3 = f(z + 0.5 * dt * k2)
            k4 = f(z + dt * k3)
            z = z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        drift.append(abs(energy(z) - E0) / abs(E0))
    # the fastest mode is ~1083 rad/s: RK4 loses (dt w)^6/144 of an oscillator's energy
    # per step, 200 x 0.108^6/144 = 2.2e-6 at dt = 1e-4 (measured 2.1e-6) and at most
    # 400 x 0.054^6/144 = 7e-8 at 5e-5 (measured 1.5e-9)
    assert drift[1] < 1e-6, drift
    assert drift[0] / drift[1] > 10, drift


def test_modes_command_against_the_exact_clamped_tip_body_frequencies(tmp_path):
    """modelgen modes (joints locked, no gravity) on a beam carrying a rigid body at its
    end (centroid on the end, principal axes the beam's): the planes and the twist
    decouple, and each lowest frequency is the exact clamped beam's with that tip body
    (bending: modelgen.checks.exact's frequency equation with the tip mass and its
    inertia about the bending axis; twist: beta tan beta = rho Ip L / J_tip)."""
    import json
    from scipy.optimize import brentq
    from modelgen.checks.exact import clamped_mass_frequencies
    Mt, Ixx, Iyy, Izz = 0.5, 4e-3, 3e-3, 2e-3
    body = CANTILEVER.replace('<link name="tip"/>', f"""<link name="tip"/>
  <joint name="j2" type="revolute"><parent link="tip"/><child link="l2"/>
    <origin xyz="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="l2"><inertial><origin xyz="0 0 0"/><mass value="{Mt}"/>
    <inertia ixx="{Ixx}" ixy="0" ixz="0" iyy="{Iyy}" iyz="0" izz="{Izz}"/></inertial>
  </link>""")
    toml = _beam_toml(modes="{ bending = 6, torsion = 5 }").replace('end = "tip"',
                                                                     'end = "l2"')
    p = _write(tmp_path, toml, body.format(tip="0.8 0 0"))
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"}
    r = subprocess.run([sys.executable, "-m", "modelgen.cli", "modes", str(p), "--config",
                        "0.3", "0", "--json"], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    omega = np.array(json.loads(r.stdout)["omega"])
    L, mu, Ip, EIy, EIz, GJ = 0.8, 0.9, 2e-3, 300.0, 700.0, 150.0
    wy = clamped_mass_frequencies(L, mu, EIy, Mt, Izz, 1)[0]
    wz = clamped_mass_frequencies(L, mu, EIz, Mt, Iyy, 1)[0]
    bt = brentq(lambda b: b * math.tan(b) - Ip * L / Ixx, 1e-9, math.pi / 2 - 1e-9)
    wt = bt * math.sqrt(GJ / (Ip * L**2))
    for w in (wy, wz, wt):
        near = omega[np.argmin(np.abs(omega - w))]
        # Rayleigh-Ritz with s^2..s^7 (s..s^5 for the twist): from above, measured
        # 3e-13, 9e-13 (bending), 1e-14 (twist); -1e-12: the root finder's round-off
        assert -1e-12 <= near / w - 1 < 1e-8, (near, w)
    r = subprocess.run([sys.executable, "-m", "modelgen.cli", "modes", str(p), "--joints",
                        "free"], capture_output=True, text=True, env=env)
    assert r.returncode == 2 and "--joints free" in r.stderr, r.stderr


def test_gravity_sag_of_a_horizontal_cantilever_with_a_tip_body(tmp_path):
    """flexible.frequencies' equilibrium in gravity: a horizontal beam (EI_z resisting the
    vertical deflection) with a tip mass sags by the exact Euler-Bernoulli
    mu g L^4 / (8 EI) + Mt g L^3 / (3 EI) (the quartic and cubic lie in the span of three
    polynomial modes; the beam's points move linearly in the modes, so the equilibrium
    is the linear one) and does not bend sideways or twist."""
    import casadi as ca
    Mt = 0.5
    body = CANTILEVER.replace('rpy="0.3 -0.2 0.1"', 'rpy="0 0 0"').replace(
        '<link name="tip"/>', f"""<link name="tip"/>
  <joint name="j2" type="revolute"><parent link="tip"/><child link="l2"/>
    <origin xyz="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="l2"><inertial><origin xyz="0 0 0"/><mass value="{Mt}"/>
    <inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial>
  </link>""")
    toml = _beam_toml(modes="{ bending = 3, torsion = 1 }",
                      gravity="[gravity]\ng = 9.81\ndirection = [0, 0, -1]").replace(
        'end = "tip"', 'end = "l2"')
    arm = flexurdf.load(_write(tmp_path, toml, body.format(tip="0.8 0 0")))
    q = np.array([0.7, 0.0])
    omega, xe = fx.frequencies(arm, q)
    d = fx.derive(arm)
    fk = ca.Function("fk", [d.x], [d.p])
    p_sag = np.array(fk(np.r_[q, xe])).ravel()
    p_rigid = np.array(fk(np.r_[q, np.zeros(arm.n_modes)])).ravel()
    L, mu, EIz, g = 0.8, 0.9, 700.0, 9.81
    exact = mu * g * L**4 / (8 * EIz) + Mt * g * L**3 / (3 * EIz)
    np.testing.assert_allclose(p_sag - p_rigid, [0, 0, -exact], rtol=0, atol=1e-10 * exact)
    assert np.all(omega > 0)


# ------------------------------------------------------------------ code generation

TWO_JOINTS = """<robot name="two">
  <link name="base"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="beam"/>
    <origin xyz="0 0 0.1" rpy="0.3 -0.2 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="beam"/>
  <joint name="j2" type="revolute"><parent link="beam"/><child link="l2"/>
    <origin xyz="0.8 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="l2"><inertial><origin xyz="0.1 0.02 -0.03"/><mass value="0.4"/>
    <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.002"/></inertial></link>
  <joint name="ee" type="fixed"><parent link="l2"/><child link="tool"/>
    <origin xyz="0.3 0 0.05" rpy="0 0 0"/></joint>
  <link name="tool"/>
</robot>"""
GRAVITY = "[gravity]\ng = 9.81\ndirection = [0, 0, -1]"


def _two(tmp_path, modes="{ bending = 2, torsion = 1 }", extra="damping = 0.002"):
    toml = _beam_toml(gravity=GRAVITY, modes=modes, extra=extra).replace(
        'end = "tip"', 'end = "tool"')
    return flexurdf.load(_write(tmp_path, toml, TWO_JOINTS))


def test_slot_functions_against_the_independent_numpy_model(tmp_path):
    """The descriptor's functions (CasADi, Kane's form) against checks/flexref.py (numpy,
    geometric Jacobians propagated frame by frame, complex-step time derivatives) at
    random states of the two-joint arm in gravity, including Lagrange's bias
    Mdot qd - 1/2 d(qd^T M qd)/dq + g from the reference's complex-step dM, fd, the rigid
    slots, K and D; and the Lagrangian (Christoffel) bias of spatial.flexible. Every
    quantity is a sum of O(n_elements n) rounded products: 1e-12 of its scale."""
    from modelgen.checks.flexref import FlexReference
    from modelgen.spatial import flexfunctions as ff
    arm = _two(tmp_path, modes="{ bending = 1, torsion = 1 }")
    fns = {g.slot: g.fn for g in ff.functions(arm)}
    assert list(fns) == [s for s in ff.FUNCTIONS if s != "rigid_ik"]
    ref = FlexReference(arm)
    old = fx.functions(arm)
    ev = lambda s, *a: np.array(fns[s](*a))
    rng = np.random.default_rng(7)
    n, N = arm.n_q, arm.n_joints

    def close(got, want, scale=None, rtol=1e-12):
        got = np.asarray(got).reshape(np.shape(want))
        s = scale if scale is not None else max(np.abs(want).max(), 1e-300)
        assert np.abs(got - want).max() <= rtol * s, (np.abs(got - want).max(), s)

    for _ in range(3):
        x = np.r_[rng.uniform(-3, 3, N), rng.uniform(-0.05, 0.05, n - N)]
        xd = np.r_[rng.uniform(-2, 2, N), rng.uniform(-1, 1, n - N)]
        M = ref.mass(x)
        close(ev("mass", x), M)
        close(ev("fk", x), ref.fk(x))
        close(ev("jac", x), ref.jac(x))
        close(ev("jdot_qd", x, xd), ref.jdot_qd(x, xd))
        close(ev("jdot", x, xd) @ xd, ref.jdot_qd(x, xd))
        sc = (np.abs(M).max() * max(1.0, np.abs(xd).max()) ** 2
              + np.abs(ref.gravity_force(x)).max())
        close(ev("coriolis", x, xd), ref.coriolis(x, xd), sc)
        close(ev("bias", x, xd), ref.bias(x, xd), sc)
        close(ev("bias", x, xd), ref.bias_lagrange(x, xd), sc)
        close(np.array(old["nle"](x, xd)), ref.bias(x, xd), sc)
        tau = rng.uniform(-2, 2, N)
        a = ref.forward_dynamics(x, xd, tau)
        sa = np.abs(a).max() * np.linalg.cond(M)
        close(ev("fd", x, xd, tau), a, sa)
        for s in ("rigid_fk", "rigid_jac", "rigid_mass"):
            close(ev(s, x[:N]), ref.rigid(s, x[:N]))
        for s in ("rigid_coriolis", "rigid_jdot_qd"):
            close(ev(s, x[:N], xd[:N]), ref.rigid(s, x[:N], xd[:N]), sc)
        # fd_derivs: qdd = fd, the Jacobians against Richardson-extrapolated central
        # differences of the reference's fd, (4 D(h) - D(2h)) / 3 at h = 1e-4: truncation
        # h^4 / 30 of the fifth derivative (the fastest mode's omega^4 ~ 1e10 times 1e-16
        # times |J|), rounding ~ 1e-14 cond |a| / h
        r = [np.array(v) for v in fns["fd_derivs"](x, xd, tau)]
        close(r[0], a, sa)
        h = 1e-4
        for arg, Jx in ((0, r[1]), (1, r[2]), (2, r[3])):
            base = [x, xd, tau]
            for j in range(base[arg].size):
                def D(step):
                    up, dn = list(base), list(base)
                    up[arg] = base[arg] + step * np.eye(base[arg].size)[j]
                    dn[arg] = base[arg] - step * np.eye(base[arg].size)[j]
                    return (ref.forward_dynamics(*up) - ref.forward_dynamics(*dn)) / (2 * step)
                col = (4 * D(h) - D(2 * h)) / 3
                close(Jx[:, j], col, max(1.0, np.abs(Jx).max()), rtol=1e-7)
    K, D = fx.stiffness_damping(arm)
    close(K, ref.K)
    close(D, ref.D)


def test_generate_and_check_end_to_end(tmp_path):
    """`modelgen generate` writes an mg_model folder whose self-test passes, and
    `modelgen check --dir` compares it with CasADi, the numpy reference and Pinocchio
    (or skips that without Pinocchio). One bending mode per plane keeps the C small."""
    import json
    arm = _two(tmp_path, modes="{ bending = 1, torsion = 0 }")
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin:/usr/local/bin"}
    out = tmp_path / "gen"
    for extra, word in ((["--real", "float"], "--real"), (["--modes", "2"], "--modes")):
        r = subprocess.run([sys.executable, "-m", "modelgen.cli", "generate", arm.source,
                            "--out", str(out), *extra], capture_output=True, text=True, env=env)
        assert r.returncode == 2 and word in r.stderr, r.stderr
        assert not out.exists()
    r = subprocess.run([sys.executable, "-m", "modelgen.cli", "generate", arm.source,
                        "--out", str(out)], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    assert "instructions after CSE" in r.stdout and f"{arm.cname}_fd_derivs" in r.stdout
    h = (out / f"{arm.cname}_model.h").read_text()
    assert f"#define {arm.cname.upper()}_N_Q {arm.n_q}" in h
    assert f"#define {arm.cname.upper()}_N_OUT 3" in h
    # the folder's make check at -O0 (the strict warnings kept): a third of -O2's time
    env["CFLAGS"] = "-std=c99 -O0 -Wall -Wextra -Werror -pedantic"
    r = subprocess.run([sys.executable, "-m", "modelgen.cli", "check", arm.source, "--dir",
                        str(out), "--samples", "5", "--json"],
                       capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    status = {c["name"]: c["status"] for c in json.loads(r.stdout)["checks"]}
    assert status["C vs CasADi evaluation"] == "passed", status
    assert status["C vs independent numpy model (checks/flexref.py)"] == "passed", status
    assert any(k.startswith("the folder's own build") and v == "passed"
               for k, v in status.items()), status


# ------------------------------------------------------------------ the finite-element reference

def test_frequencies_against_the_spatial_finite_element_model(tmp_path):
    """tests/references/fe_spatial.py (12-DOF Euler-Bernoulli elements with torsion,
    consistent mass, inextensible like the model) of the two-joint arm without gravity,
    at two configurations, joints locked (clamped) and free: the assumed-mode frequencies
    decrease as modes are added (nested polynomial bases: Rayleigh-Ritz) and reach the
    FE ones from above. The FE's mesh error (h^2 for the linear torsion elements, h^4 in
    bending) is removed by extrapolating 24 and 48 elements, (4 f48 - f24) / 3, with the
    uncertainty |f24 - f48| / 3 plus 1e-8 f for the eigensolver's rounding (K ~ EI / l^3:
    meshes of 24 to 80 elements scatter by up to 4e-9 of f). The lowest three with 6 + 6
    bending and 5 torsion modes lie within that of the FE. Also the joint block of the FE
    mass matrix (zero deflection) is the model's M_rr to rounding (the consistent mass
    integrates rigid motion exactly)."""
    from references.fe_spatial import SpatialFE
    src = _beam_toml().replace('end = "tip"', 'end = "tool"')
    seq = ((1, 1), (2, 1), (3, 2), (6, 5))
    arms = []
    for nb, nt in seq:
        p = _write(tmp_path, src.replace("bending = 2, torsion = 1",
                                         f"bending = {nb}, torsion = {nt}"),
                   TWO_JOINTS, name=f"a{nb}{nt}.toml")
        arms.append(flexurdf.load(p))
    import casadi as ca
    for q in (np.array([0.4, -0.9]), np.array([-2.0, 1.3])):
        fe = SpatialFE(arms[-1], 24)
        for joints in ("locked", "free"):
            f24 = fe.frequencies(q, joints)[:3]
            f48 = SpatialFE(arms[-1], 48).frequencies(q, joints)[:3]
            fex = (4 * f48 - f24) / 3
            unc = np.abs(f24 - f48) / 3 + 1e-8 * f48
            prev = None
            for arm in arms:
                d = fx.derive(arm)
                x = np.r_[q, np.zeros(arm.n_modes)]
                if joints == "locked":
                    w = fx.frequencies(arm, q)[0]
                else:
                    M = np.array(ca.Function("M", [d.x], [d.M])(x))
                    import scipy.linalg
                    lam = scipy.linalg.eigh(d.K, 0.5 * (M + M.T), eigvals_only=True)[2:]
                    w = np.sqrt(np.clip(lam, 0, None))
                k = min(3, len(w))
                assert np.all(w[:k] >= fex[:k] - unc[:k]), (joints, w[:k], fex)
                if prev is not None:
                    assert np.all(w[:k] <= prev[:k] * (1 + 1e-12)), (joints, w[:k], prev)
                prev = w
            assert np.all(np.abs(prev[:3] - fex) <= unc), (joints, prev[:3], fex, unc)
        Mrr = np.array(ca.Function("M", [fx.derive(arms[0]).x], [fx.derive(arms[0]).M])(
            np.r_[q, np.zeros(arms[0].n_modes)]))[:2, :2]
        np.testing.assert_allclose(fe.rigid_mass(q), Mrr, rtol=0, atol=1e-13 * np.abs(Mrr).max())

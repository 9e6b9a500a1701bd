"""An independent spatial finite-element model of a URDF arm with flexible links, linearised
at a configuration (numpy only; a test-only reference for modelgen.spatial.flexible).

It shares no code and no formulation with modelgen.spatial: it reads the parsed
description (modelgen.description.flexurdf dataclasses: the chain's joint origins, axes,
rigid bodies, each beam's frame, length and stiffness) and cuts every beam into `n_el`
two-node Euler-Bernoulli elements with torsion (12 DOF: per node the displacement u, v, w
and the rotation theta_x, theta_y, theta_z in the beam's axes e1, e2, e3):

- bending along e2 with EI_y and along e3 with EI_z: Hermite cubics, stiffness
  EI/l^3 [12 6l -12 6l; 6l 4l^2 -6l 2l^2; ...], consistent mass mu l/420 [156 22l 54 -13l;
  ...] on (v, theta_z) and on (w, -theta_y); no rotary inertia of the sections in bending
  (as the assumed-mode model: the sections carry their polar inertia only);
- torsion: linear, GJ/l [1 -1; -1 1], consistent mass Ip l/6 [2 1; 1 2];
- inextensible (as the assumed-mode model): every node's axial displacement is the beam
  root's, so no axial stiffness enters; the axial consistent mass mu l/6 [2 1; 1 2].

Rigid bodies carry their mass and inertia about their centre of mass. Small motions of
the chain about the configuration q (no deflection) are written in independent
coordinates z = [joint increments (joints free) ; per beam 5 DOF per node 1..n_el,
relative to the rigid motion of the beam's root carried to the node]; every
point's motion (translation du, rotation dtheta in world axes) is a matrix of z, carried
from the base: a rigid offset d maps (du, dtheta) to (du + dtheta x d, dtheta), a joint
adds its world axis to dtheta, a beam's root node moves with its link frame and its end
node carries the next joint. Then M = sum G^T M_e G, K = sum G^T K_e G and the natural
frequencies solve K z = omega^2 M z. Joints locked: the joint columns are dropped
(clamped chain). No gravity (the linearisation about the undeformed configuration).
"""
from __future__ import annotations

import numpy as np
import scipy.linalg


def _rot_axis(k, q):
    k = np.asarray(k, float)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(q) * K + (1.0 - np.cos(q)) * (K @ K)


def _skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]], float)


def _bending(l, EI, mu):
    k = EI / l ** 3 * np.array([[12, 6 * l, -12, 6 * l], [6 * l, 4 * l * l, -6 * l, 2 * l * l],
                                [-12, -6 * l, 12, -6 * l], [6 * l, 2 * l * l, -6 * l, 4 * l * l]])
    m = mu * l / 420 * np.array([[156, 22 * l, 54, -13 * l], [22 * l, 4 * l * l, 13 * l, -3 * l * l],
                                 [54, 13 * l, 156, -22 * l], [-13 * l, -3 * l * l, -22 * l, 4 * l * l]])
    return k, m


def element(l, EI_y, EI_z, GJ, mu, Ip):
    """12 x 12 stiffness and consistent mass in the beam's axes, DOF per node
    [u, v, w, theta_x, theta_y, theta_z], node a then node b."""
    K, M = np.zeros((12, 12)), np.zeros((12, 12))
    ax = [0, 6]
    M[np.ix_(ax, ax)] += mu * l / 6 * np.array([[2, 1], [1, 2]])
    tx = [3, 9]
    K[np.ix_(tx, tx)] += GJ / l * np.array([[1, -1], [-1, 1]])
    M[np.ix_(tx, tx)] += Ip * l / 6 * np.array([[2, 1], [1, 2]])
    # (v, theta_z): dv/dx = theta_z; (w, theta_y): dw/dx = -theta_y
    for dofs, sign, EI in (([1, 5, 7, 11], 1.0, EI_y), ([2, 4, 8, 10], -1.0, EI_z)):
        S = np.diag([1.0, sign, 1.0, sign])
        kb, mb = _bending(l, EI, mu)
        K[np.ix_(dofs, dofs)] += S @ kb @ S
        M[np.ix_(dofs, dofs)] += S @ mb @ S
    return K, M


class SpatialFE:
    def __init__(self, arm, n_el: int = 16):
        self.arm, self.n_el = arm, n_el
        self.beams = {b.body: b for b in arm.beams}

    def matrices(self, q, joints: str = "locked"):
        """(M, K) in z at the joint angles q; joints "locked" (clamped) or "free"."""
        arm, ne = self.arm, self.n_el
        N = arm.n_joints
        nj = N if joints == "free" else 0
        nz = nj + sum(5 * ne for _ in arm.beams)
        M, K = np.zeros((nz, nz)), np.zeros((nz, nz))
        R, p = np.eye(3), np.zeros(3)
        A = np.zeros((6, nz))          # (du; dtheta) of the point p, world axes
        col = nj
        bodies = arm.rigid.bodies

        def move(A, d):
            B = A.copy()
            B[:3] -= _skew(d) @ A[3:]
            return B

        for i, body in enumerate(bodies):
            c = np.array(body.p0, float)
            if i - 1 in self.beams:
                b0 = self.beams[i - 1]
                c = c - b0.length * np.array(b0.frame[0])
            d = R @ c
            p, A = p + d, move(A, d)
            R0, axis = np.array(body.R0, float), np.array(body.axis, float)
            if nj:
                A = A.copy()
                A[3:, i] += R @ R0 @ axis
            R = R @ R0 @ _rot_axis(axis, q[i])
            if i not in self.beams:
                rc = R @ np.array(body.com, float)
                G = move(A, rc)
                Mb = np.zeros((6, 6))
                Mb[:3, :3] = body.mass * np.eye(3)
                Mb[3:, 3:] = R @ np.array(body.inertia, float) @ R.T
                M += G.T @ Mb @ G
                continue
            b = self.beams[i]
            Rb = R @ np.array(b.frame, float).T        # world <- beam axes
            l = b.length / ne
            Ke, Me = element(l, b.EI[0], b.EI[1], b.GJ, b.mass_per_length, b.polar_inertia)
            root = np.vstack([Rb.T @ A[:3], Rb.T @ A[3:]])   # local DOF of node 0

            def node(k, start):
                """Node k: the root's rigid motion carried to s_k, plus five DOF
                (v, w, theta_x, theta_y, theta_z) relative to it; the axial one is the
                root's (inextensible; the rigid transport keeps it)."""
                Ak = move(A, k * l * Rb[:, 0])
                L = np.vstack([Rb.T @ Ak[:3], Rb.T @ Ak[3:]])
                for r, j in zip((1, 2, 3, 4, 5), range(5)):
                    L[r, start + j] += 1.0
                return L

            nodes = [root] + [node(k, col + 5 * (k - 1)) for k in range(1, ne + 1)]
            col += 5 * ne
            for k in range(ne):
                G = np.vstack([nodes[k], nodes[k + 1]])
                M += G.T @ Me @ G
                K += G.T @ Ke @ G
            tip = nodes[-1]
            A = np.vstack([Rb @ tip[:3], Rb @ tip[3:]])
            p = p + b.length * Rb[:, 0]
        return M, K

    def frequencies(self, q, joints: str = "locked"):
        """Natural frequencies (rad/s, ascending); with the joints free the N zero ones
        (rigid motions of the joints) are left out."""
        M, K = self.matrices(q, joints)
        lam = scipy.linalg.eigh(K, M, eigvals_only=True)
        lam = np.sort(lam)
        if joints == "free":
            lam = lam[self.arm.n_joints:]
        return np.sqrt(np.clip(lam, 0.0, None))

    def rigid_mass(self, q):
        """The joint block of M with the joints free (zero deflection)."""
        M, _ = self.matrices(q, "free")
        N = self.arm.n_joints
        return M[:N, :N]

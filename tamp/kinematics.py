"""The arm's body poses for many configurations at once, from a Drake plant's own joints.

Drake answers one configuration a call: ~35 us for the ten boxed bodies of the Panda (SetPositions, then one
EvalBodyPoseInWorld and GetAsMatrix4 a body through pybind).  The dense re-check's gap steps, the line test of
straight moves and a carried move's TCP caps each need tens of configurations, known in advance; numpy takes
them together in ~30-60 us, as does the held object's tilt test, a batch of leans at a time.  Single
configurations (OMPL's validity test, the TCP of one IK answer) stay with Drake.  A test holds both to the same
poses.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Chain:
    """A serial chain of revolute joints with welded bodies between and after them.

    Joint k turns by q[k] about its axis: X_W(body after k) = X_W(body before k) @ (P0 + sin q P1 + (1 - cos q) P2)
    (Rodrigues' formula folded into the joint's fixed frames); each body is a fixed pose from the body after one
    joint (or from the world, before the first)."""
    P: np.ndarray            # (joints, 3, 4, 4): P0, P1, P2 of each joint
    after: np.ndarray        # (bodies,) the joint each body rides after (-1: the world's)
    X_JB: np.ndarray         # (bodies, 4, 4) each body's pose in the frame after that joint


def chain_of(plant, context, bodies) -> Chain:
    """The chain that places `bodies` of `plant` (a finalized MultibodyPlant whose positions are only the chain's
    revolute joints, in order), read at `context`."""
    joints = sorted((plant.get_joint(i) for i in plant.GetJointIndices() if plant.get_joint(i).num_positions() == 1),
                    key=lambda joint: joint.position_start())
    if [j.position_start() for j in joints] != list(range(plant.num_positions())):
        raise ValueError("the plant's positions are not one revolute joint each")
    q = plant.GetPositions(context).copy()
    plant.SetPositions(context, np.zeros_like(q))
    try:
        P, links = [], []
        for joint in joints:
            X_WP = plant.EvalBodyPoseInWorld(context, joint.parent_body()).GetAsMatrix4()
            A = X_WP @ joint.frame_on_parent().GetFixedPoseInBodyFrame().GetAsMatrix4()    # world to F at q = 0
            B = np.linalg.inv(joint.frame_on_child().GetFixedPoseInBodyFrame().GetAsMatrix4())    # M to child
            K = np.zeros((4, 4))
            x, y, z = joint.revolute_axis()
            K[:3, :3] = [[0, -z, y], [z, 0, -x], [-y, x, 0]]
            P.append([A @ B, A @ K @ B, A @ K @ K @ B])
            links.append(joint.child_body())
        # X_W(child k) = X_W(parent k) X_PF R(q_k) X_MC with R = I + sin K + (1 - cos) K^2, and joint k's parent
        # rides on child k-1 (checked below): so X_W(child k) = X_W(child k-1) @ T_k, where T_k is P above (taken at
        # q = 0, in the world) brought into child k-1's frame at q = 0.
        X_child0 = [plant.EvalBodyPoseInWorld(context, link).GetAsMatrix4() for link in links]
        parents = [np.eye(4)] + X_child0[:-1]
        P = np.array([[np.linalg.inv(parents[k]) @ p for p in P[k]] for k in range(len(joints))])
        outboard = [set(plant.GetBodiesKinematicallyAffectedBy([j.index()])) for j in joints]
        def moved_by(body) -> list:
            return [n for n, moved in enumerate(outboard) if body.index() in moved]
        if any(moved_by(joint.parent_body()) != list(range(k)) for k, joint in enumerate(joints)):
            raise ValueError("the plant's joints are not one serial chain")
        after, X_JB = [], []
        for body in bodies:
            k = len(moved_by(body)) - 1
            X_WB = plant.EvalBodyPoseInWorld(context, body).GetAsMatrix4()
            after.append(k)
            X_JB.append(X_WB if k < 0 else np.linalg.inv(X_child0[k]) @ X_WB)
        return Chain(P, np.array(after), np.array(X_JB))
    finally:
        plant.SetPositions(context, q)


def body_poses(chain: Chain, qs, which=None) -> np.ndarray:
    """X_W of each of the chain's bodies (or those `which` indexes) at each configuration,
    (configurations, bodies, 4, 4); (configurations, 4, 4) for one body's index."""
    qs = np.atleast_2d(np.asarray(qs, float))
    m, n = qs.shape
    s, c = np.sin(qs)[:, :, None, None], 1.0 - np.cos(qs)[:, :, None, None]
    T = chain.P[:, 0] + s * chain.P[:, 1] + c * chain.P[:, 2]                       # (m, joints, 4, 4)
    frames = np.empty((m, n + 1, 4, 4))                                             # the world, then after each joint
    frames[:, 0], frames[:, 1] = np.eye(4), T[:, 0]
    for k in range(1, n):
        np.matmul(frames[:, k], T[:, k], out=frames[:, k + 1])
    which = slice(None) if which is None else which
    return frames[:, chain.after[which] + 1] @ chain.X_JB[which]

"""Benchmark: how much of the ARX5's torque clips the kettlebell push needs (Go2 + ARX5, statics).

For a hand pose of the push, ``placo_wbc``'s whole-body IK is solved to convergence on the
floor scene's default stance (the body leans as it does for the target), and the arm's static
torques are computed with pinocchio: gravity plus the force the kettlebell pushes back with,
``tau = g - Jc^T F`` at the contact point. The force is the one that keeps the bell sliding,
``friction * m * g / (cos(a) - friction * sin(a))`` for a push ``a`` below horizontal (the
task's defaults: 10 lb, floor friction 0.5). Per hand distance ahead of the base it prints each
joint's share of its torque clip (facts §3: 20, 20, 15, 7, 5, 5 N m) and the largest push force
the clips allow, and its ratio to the force the bell needs (the baseline: 1.0x is just enough).

Two hand poses:

* ``cradle`` (the scripted push, :mod:`policies.scripted.push`): the gripper pointing straight
  down, tips 2.5 cm above the floor; the vertical fingers touch the bell at its equator, so the
  push is horizontal, 4.4 cm up the fingers: the wrist (joint 4) carries it over 0.27 m.
* ``axial``: the closed fingers' end face pushing along the gripper's axis, 30 deg below
  horizontal, through the bell's centre: the wrist carries none of it (for comparison; a face
  2.4 cm across that the bell slides off, not what the expert does).

Run: ``python benchmarks/push_torque_budget.py [--reach 0.40,0.45,0.55,0.65]``.
"""

from __future__ import annotations

import argparse

import numpy as np
import pinocchio as pin

from embodiments.go2_arx5 import pinocchio_model as pm
from embodiments.go2_arx5.placo_wbc.floor_run import converged_ik
from policies.scripted.poses import tcp_forward
from policies.scripted.push import PUSH_HEIGHT_M, PUSH_PITCH_RAD
from tasks.kettlebell_push.config import KettlebellPushOptions
from tasks.kettlebell_push.scene import KettlebellSize

GRAVITY = 9.81
AXIAL_RAD = np.radians(30.0)
IK_ITERATIONS = 300


def pushes(reach: float, size: KettlebellSize) -> dict[str, tuple[np.ndarray, np.ndarray, float]]:
    """Per pose: ``(T_world_tcp (4, 4), contact point (3,), push angle below horizontal [rad])``
    with the hand ``reach`` [m] ahead of the standing base (floor scene: base above the origin)."""
    cradle = tcp_forward(0.0, [reach, 0.0, PUSH_HEIGHT_M], PUSH_PITCH_RAD)
    contact = cradle[:3, 3] + [0.0, 0.0, size.bell_centre_z - PUSH_HEIGHT_M]  # the equator, up the fingers
    d = np.array([np.cos(AXIAL_RAD), 0.0, -np.sin(AXIAL_RAD)])
    tip = np.array([reach, 0.0, size.bell_centre_z + size.radius * np.sin(AXIAL_RAD)])
    axial = tcp_forward(0.0, tip, AXIAL_RAD)
    assert np.allclose(axial[:3, 2], d)  # the TCP z (approach) is the push direction
    return {"cradle": (cradle, contact, 0.0), "axial": (axial, tip, AXIAL_RAD)}


def budget(T_target: np.ndarray, contact: np.ndarray, angle: float, force_needed: float) -> dict:
    """Solve the IK for ``T_target`` and return the arm's clip shares and the largest push force."""
    scene, controller = converged_ik(T_target, IK_ITERATIONS)
    reach_error = float(np.linalg.norm(controller.ik.frame("tcp")[:3, 3] - T_target[:3, 3]))
    model, data = controller.model, controller.data
    q = controller.ik.q  # placo's configuration is pinocchio's (free flyer first)
    arm = slice(pm.NV_BASE + scene.embodiment.arm_joints.start, None)
    g = pin.computeGeneralizedGravity(model, data, q)[arm]
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    tcp = model.getFrameId("tcp")
    J = pin.getFrameJacobian(model, data, tcp, pin.LOCAL_WORLD_ALIGNED)[:, arm]
    r = contact - data.oMf[tcp].translation
    J_contact = J[:3] - np.cross(r, J[3:].T).T  # linear velocity of the contact point
    push_direction = np.array([np.cos(angle), 0.0, -np.sin(angle)])  # force on the bell, unit
    per_newton = J_contact.T @ push_direction  # tau = g + F * per_newton (the bell pushes back: -F d)
    clip = scene.embodiment.torque_clip[scene.embodiment.arm_joints]
    tau = g + force_needed * per_newton
    # the largest F >= 0 with |g + F a| <= clip on every joint
    limits = [np.inf if abs(a) < 1e-9 else max((np.sign(a) * c - gj) / a, 0.0) for gj, a, c in zip(g, per_newton, clip)]
    return {"share": np.abs(tau) / clip, "force_max": float(min(limits)), "reach_error": reach_error,
            "base_pitch_deg": float(np.degrees(np.arcsin(-controller.ik.frame("base")[2, 0])))}  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reach", default="0.40,0.45,0.55,0.65", help="hand distances ahead of the base [m]")
    args = parser.parse_args()
    options = KettlebellPushOptions()
    size = KettlebellSize.for_weight(options.weight_lb)
    mu = options.floor_friction
    print(f"kettlebell {size.mass:.2f} kg, floor friction {mu}; arm torque clips (N m) 20 20 15 7 5 5")
    print(f"{'pose':7s} {'reach m':>7s} {'push N':>7s} {'IK err cm':>9s} {'pitch deg':>9s}  share of clip, joints 1-6      "
          f"{'max N':>6s} {'x needed':>8s}")  # fmt: skip
    for reach in (float(x) for x in args.reach.split(",")):
        for name, (T, contact, angle) in pushes(reach, size).items():
            needed = mu * size.mass * GRAVITY / (np.cos(angle) - mu * np.sin(angle))
            b = budget(T, contact, angle, needed)
            shares = " ".join(f"{s:4.2f}" for s in b["share"])
            print(f"{name:7s} {reach:7.2f} {needed:7.1f} {100 * b['reach_error']:9.2f} {b['base_pitch_deg']:9.1f}  {shares}  "
                  f"{b['force_max']:6.1f} {b['force_max'] / needed:7.2f}x", flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

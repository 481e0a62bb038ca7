"""The README's example: one control step of Talos standing on both soles."""
import numpy as np

import wbc
from contacts import foot_contact
from tasks import ComTask, FrameOrientationTask, PostureTask

robot = wbc.load_robot("talos")                      # Pinocchio model, free-flyer root
q = robot.q_reference("half_sitting")                # q = [x y z qx qy qz qw, joints]
v = np.zeros(robot.nv)                               # v = [base twist (base frame), joint rates]
robot.update(q, v)

feet = [foot_contact(robot, "left"), foot_contact(robot, "right")]   # PlaneContact, 21 x 13 cm
com = ComTask(robot.com + [0.0, 0.02, -0.01], kp=100.0)             # move the CoM 2 cm left, 1 cm down
torso = FrameOrientationTask("torso_2_link", np.eye(3), kp=30.0)
posture = PostureTask(robot, q, kp=10.0, weight=1e-3)

controller = wbc.QPController(robot, feet, [com, torso, posture])    # η = 0.1: the energy's weight
result = controller.step(q, v)                       # τ^k, predicted q̈ and f_c, status

print("tau_k [N·m]:", np.round(result.tau[:6], 1), "...")
for name, f in result.forces.items():                # robot-on-ground: F_z < 0
    print(f"{name}: F = {np.round(f[:3], 1)} N, M = {np.round(f[3:], 1)} N·m")
print("status:", result.status.ok, result.status.qp_status, f"{result.status.timings_us['total']:.0f} µs")

closed = wbc.ClosedFormController(robot, feet, [ComTask(robot.com + [0.0, 0.02, -0.01], kp=100.0, hard=True)])
print("closed form, same CoM task:", np.round(closed.step(q, v).tau[:6], 1), "...")

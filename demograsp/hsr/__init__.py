"""The Toyota HSR as a pure model, shared by every process: kinematic chain (:mod:`.kinematics`),
gripper geometry (:mod:`.gripper`) and whole-body IK (:mod:`.ik`). No simulator here.
"""

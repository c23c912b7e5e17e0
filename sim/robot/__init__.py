"""The simulated Toyota HSR body in PyBullet: the robot (:mod:`.hsr`), its URDF (:mod:`.hsr_urdf`),
whole-body IK with collision checks (:mod:`.collisions`) and physical grasp execution (:mod:`.grasping`).
"""

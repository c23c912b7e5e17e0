"""The simulated human demonstrator: the hand as a PyBullet body (:mod:`.hand_body`), how it holds
an object (:mod:`.hand_grasp`) and the recording of a demonstration folder (:mod:`.recorder`).
"""

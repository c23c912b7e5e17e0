"""The simulated world: objects (:mod:`.objects`, :mod:`.builtins`, :mod:`.urdf`), table scenes
(:mod:`.scene`, :mod:`.placement`), camera rendering (:mod:`.render`) and one whole world with the
robot in it (:mod:`.world`).
"""

"""The grasper: scene frames in, HSR grasps out, for every stored object it finds.

Not built yet: see ``demograsp grasper serve --help``.
"""

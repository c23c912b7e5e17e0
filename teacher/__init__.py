"""The teacher: a demonstration folder in, an object-plus-hand library record out.

Not built yet: see ``demograsp teach --help``.
"""

"""The ``demograsp sim ...`` subcommands and the ``demograsp demo`` showcase; each module stays
light at import time (heavy imports inside the handlers) so ``--help`` is instant.
"""

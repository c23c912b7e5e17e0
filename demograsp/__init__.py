"""demograsp."""

"""grasper."""

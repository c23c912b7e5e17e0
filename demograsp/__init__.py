"""DemoGrasp: few-shot robotic grasping from human demonstration.

Shared pieces of the services: errors, paths, zenoh keys, transport flags and the wire
protocol. The system itself lives in the ``teacher``, ``library``, ``grasper`` and ``sim``
packages.
"""

__version__ = "0.1.0"
__all__ = ["__version__"]

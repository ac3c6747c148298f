"""tilenet: an asyncio distributed runtime for an interconnected robotic tile array.

Subpackages and modules are named for what they hold: ``geometry`` (configuration
models), ``kinematics`` (single-tile IK/FK), ``workspace`` (array workspace and
material constraint), and, later, the tile agent, planning and coordinator.
"""

__version__ = "0.1.0"

"""coop-manip: cooperative mobile manipulation with implicit communication.

N robots carry an object; robot 1 (the leader) alone knows the path, the followers feel the
object through their own wrist force/torque sensor and the motion at their own attachment
point (Force-ANTS: CB-ANTS for dragged objects, P-ANTS for objects on a rolling platform).
"""

__version__ = "0.1.0"

"""The CMD's state vector: one name per entry, in the order used everywhere.

``x = [x, y, phi, theta_p, vx, vy, dphi, dtheta_p]``: the planar position and
yaw in the world frame, the pendulum's lean, the body-frame velocities
``(vx, vy)``, the yaw rate and the lean rate (3.2.34).
"""

STATE_NAMES = ("x", "y", "phi", "theta_p", "vx", "vy", "dphi", "dtheta_p")

__all__ = ["STATE_NAMES"]

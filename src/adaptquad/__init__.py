"""adaptquad: robust adaptive control of quadrotors.

Implements the system of "Robust Optimal Adaptive Trajectory Tracking Control of Quadrotor
Helicopter" (6-DOF model, Lyapunov-based adaptive controller, nonlinear disturbance observer,
time-domain performance index and PSO tuning), with the corrections listed in
``docs/paper-deviations.md``.
"""

__version__ = "0.1.0"

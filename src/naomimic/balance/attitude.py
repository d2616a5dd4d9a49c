"""The torso's orientation for the balancer: the IMU's orientation fused with its gyro (a complementary filter).

The balance state is the CoM and the soles in world axes, so an error in the torso's orientation
moves the pendulum's measured tilt theta by as much, and the capture point's rate term (theta's
finite difference over one tick, divided by omega ~ 6 /s) amplifies white noise on it many times
over. The gyro measures the rate itself. Per tick, with R the torso -> world rotation, w the gyro's
rate (rad/s, torso axes) and Exp / Log between rotation vectors and rotations:

    R_pred = R_{k-1} Exp((w_{k-1} + w_k) dt / 2)           (the gyro's rotation over the tick)
    R_k = R_pred Exp(s Log(R_pred^T R_imu)),   s = dt / (tau + dt)

so that the orientation follows the IMU's below ~1 / (2 pi tau) Hz and the integrated gyro above it:
the IMU's noise is averaged over tau, the gyro's drift and noise corrected within it. With exact
sensors the two nearly agree (the gyro's rate is sampled once a tick). On a real NAO the IMU's
orientation has no yaw (AngleX, AngleY); the filter then carries the gyro's yaw for ~tau and lets it
return to 0. ``propagated`` keeps R_pred: the balancer differentiates the tilt against it, so that
the correction's step towards the IMU (its noise, averaged but not gone) does not count as motion.
The rotations are MuJoCo's quaternion operations.
"""

from __future__ import annotations

import mujoco
import numpy as np

ATTITUDE_TIME = 0.1  # s, tau: the IMU's orientation is averaged over this, the gyro's rate trusted within it


class Attitude:
    """``attitude(imu_rotation, gyro, dt)`` -> the fused torso -> world rotation (3, 3), and
    ``attitude.propagated`` the rotation before this tick's correction (R_pred); a reading with ``dt``
    <= 0 (the first) is taken as it is; ``tau`` = 0 passes the IMU's orientation through (the estimate
    before this filter), as both."""

    def __init__(self, tau: float = ATTITUDE_TIME):
        self.tau = tau
        self._quat: np.ndarray | None = None  # the last estimate (w, x, y, z)
        self._gyro = np.zeros(3)  # the last rate (rad/s)
        self._measured, self._error = np.empty(4), np.empty(3)
        self.propagated = np.eye(3)  # R_pred of the last call

    def __call__(self, rotation: np.ndarray, gyro: np.ndarray, dt: float) -> np.ndarray:
        if self.tau <= 0.0:
            self.propagated = rotation
            return rotation
        measured = self._measured
        mujoco.mju_mat2Quat(measured, np.ascontiguousarray(rotation, dtype=float).ravel())
        if self._quat is None or dt <= 0.0:  # the first reading, or one that is no tick later
            self._quat = measured.copy()
            self.propagated = _matrix(self._quat)
        else:
            quat = self._quat
            mujoco.mju_quatIntegrate(quat, 0.5 * (self._gyro + gyro), dt)  # the trapezoidal rule
            self.propagated = _matrix(quat)
            mujoco.mju_subQuat(self._error, measured, quat)  # the rotation vector from quat to measured
            mujoco.mju_quatIntegrate(quat, self._error, dt / (self.tau + dt))
            mujoco.mju_normalize4(quat)
        self._gyro = np.array(gyro, dtype=float)
        return _matrix(self._quat)


def _matrix(quat: np.ndarray) -> np.ndarray:
    """The rotation matrix (3, 3) of a unit quaternion (w, x, y, z)."""
    rotation = np.empty(9)
    mujoco.mju_quat2Mat(rotation, quat)
    return rotation.reshape(3, 3)

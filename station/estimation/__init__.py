"""Estimators of state and wind (the moving-horizon estimator, the pose filter of the
baselines) and the actuator model that tells them what acted. Clock-free: time is passed in."""

from __future__ import annotations

from station.estimation.actuators import ActuatorModel
from station.estimation.mhe import Mhe
from station.estimation.pose_filter import PoseFilterEstimator, PoseFilterSettings
from station.estimation.wind_map import WindMap, load_wind_map

__all__ = [
    "ActuatorModel",
    "Mhe",
    "PoseFilterEstimator",
    "PoseFilterSettings",
    "WindMap",
    "load_wind_map",
]

"""Estimators of state and wind: the moving-horizon estimator and the pose filter of the
baselines. Clock-free: time is passed in."""

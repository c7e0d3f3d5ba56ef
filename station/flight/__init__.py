"""The flight core shared by every shell: the estimator/controller catalogue, the safety
supervisor and the flight metrics."""

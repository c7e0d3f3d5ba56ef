"""The ground station: vehicle parameters, the controller's model, estimation, control, safety and the CLI."""

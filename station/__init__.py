"""The ground station: vehicle parameters, model, estimation, control, safety and the CLI."""

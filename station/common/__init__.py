"""Shared vocabulary of every station room: user errors, strict TOML settings, the
estimator/controller lifecycle types. Imports nothing else of the station."""

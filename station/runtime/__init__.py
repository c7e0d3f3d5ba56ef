"""The real-time shell: the control loop on the wall clock, the device session, the flight
state machine and readiness, the flight log and the snapshot for the dashboard."""

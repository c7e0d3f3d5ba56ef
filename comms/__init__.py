"""Links between the station and the vehicle: one Link interface, UDP and Zenoh behind URIs."""

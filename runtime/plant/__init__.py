"""The plant: the coupled and decoupled equations, rotors, drag, wind, payload, disturbances."""

"""sim: simulated bus, motors, surface physics and the virtual array."""

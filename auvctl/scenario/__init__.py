"""The tracking task: reference trajectory, environmental disturbance and noise (spec 3-4)."""

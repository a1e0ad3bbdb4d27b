"""The tracking task: reference trajectory, environmental disturbance and noise (model.md §3-4)."""

"""The physics: the paper's error model, the vehicle's motion, the exact discretization and the
truth."""

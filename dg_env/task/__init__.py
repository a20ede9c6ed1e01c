"""The task: the observation and action layouts, the observation builder and the quadratic cost."""

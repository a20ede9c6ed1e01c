"""The batched simulation: a scenario's plan, the batch state, the step, randomization and
routes."""

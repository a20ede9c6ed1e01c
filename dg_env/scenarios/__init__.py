"""Scenarios: the strict YAML loader, ``extends``, trajectory CSVs and the typed builder."""

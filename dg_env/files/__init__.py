"""Reading the project's files: strict YAML mappings and the package's bundled data."""

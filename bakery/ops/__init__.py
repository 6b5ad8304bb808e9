"""Pure operations on numpy arrays: no files, no printing, no YAML."""

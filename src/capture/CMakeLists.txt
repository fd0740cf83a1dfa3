# Module capture: owner fills in.

# Module detect: owner fills in.

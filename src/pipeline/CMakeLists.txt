# Module pipeline: owner fills in.

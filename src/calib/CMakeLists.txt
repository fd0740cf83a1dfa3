# Module calib: owner fills in.

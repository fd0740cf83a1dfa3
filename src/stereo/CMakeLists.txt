# Module stereo: owner fills in.

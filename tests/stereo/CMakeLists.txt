# Tests of module stereo.

# Tests of module synth.

# Module synth: owner fills in.

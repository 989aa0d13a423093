"""Many runs: sweeps over experiment specs, the scripted reference and the reports built from
their results."""

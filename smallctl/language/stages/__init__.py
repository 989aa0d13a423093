"""The chain's stages, each a function from input artifacts to output artifacts."""

"""Files fourtex writes and reads back: the bundle, the SBM file and the GPU layout of the frequency sets
(docs/formats.md)."""

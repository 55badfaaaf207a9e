"""Fault injection and fuzzing: input generators, the fault matrix and its harness."""

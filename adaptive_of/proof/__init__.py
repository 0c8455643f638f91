"""The prover: every claim of a design checked symbolically over exact numbers, with a numeric second path."""

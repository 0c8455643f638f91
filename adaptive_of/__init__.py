"""adaptive-of: adaptive output-feedback controllers that need position only, derived and proved."""

__version__ = "0.1.0"

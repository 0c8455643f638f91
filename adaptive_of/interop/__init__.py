"""Into the engineer's other tools: FMUs run in FMPy, the loop as python-control systems."""

"""The core: errors, exact constants, the expression language, signal roles, the SymPy bridge, progress."""

"""Code generation: the controller step as one CasADi Function, its C from templates, the C toolchain."""

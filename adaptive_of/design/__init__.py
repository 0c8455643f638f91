"""The symbolic design: named CasADi definitions, the closed-loop field, the claims, and the I&I construction."""

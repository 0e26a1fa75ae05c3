"""A direct NLP solver of P1 (CasADi + IPOPT): every constraint, exact derivatives, many starts."""

"""The report: the stored rows rendered as the paper's tables and figures, quality and consistency checks."""

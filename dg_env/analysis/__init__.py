"""Analysis: rollouts, paired evaluation, statistics, exact moments, references, the score,
plots."""

"""Evaluation stage: every method on the evaluation meander (paper Section IV), summary, figures, report."""

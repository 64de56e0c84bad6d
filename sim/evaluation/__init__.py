"""Evaluation (paper Section VI): campaigns, metrics, figures, the report and the regression gate."""

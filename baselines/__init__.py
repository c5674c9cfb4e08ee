"""The thesis's classical pipelines, kept as baselines: the baseline milestones."""

"""Trajectory models of a demonstration: the GP with inducing values (the paper's
representation), the GMM/GMR baseline, multi-demonstration alignment, fit metrics."""

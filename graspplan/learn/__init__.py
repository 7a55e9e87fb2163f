"""Learning grasp affordances: S³ densities, pose mixtures fitted by EM, ICL model selection."""

from graspplan.learn.convert import from_mixture, to_mixture
from graspplan.learn.distributions import (
    fit_girdle,
    fit_watson,
    girdle_log_normalizer,
    girdle_logpdf,
    sample_girdle,
    sample_watson,
    watson_log_normalizer,
    watson_logpdf,
)
from graspplan.learn.mixture import PoseMixture, check_poses, sample_cluster

__all__ = [
    "PoseMixture",
    "check_poses",
    "sample_cluster",
    "to_mixture",
    "from_mixture",
    "watson_log_normalizer",
    "girdle_log_normalizer",
    "watson_logpdf",
    "girdle_logpdf",
    "fit_watson",
    "fit_girdle",
    "sample_watson",
    "sample_girdle",
]

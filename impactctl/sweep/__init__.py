"""Monte Carlo sweeps: one plan, many perturbed executions, success rates and landing dispersion."""

from impactctl.sweep.engine import StepSummary, SweepResult, run_sweep, summarise
from impactctl.sweep.executors import ExecutorError, run_samples
from impactctl.sweep.perturbation import Perturbation, SampleDraw, draw_sample, perturbed_plan, perturbed_task
from impactctl.sweep.sample import SampleResult, StepSample, SweepJob, sample_generator
from impactctl.sweep.statistics import LandingStats, landing_stats, wilson_interval

__all__ = ["ExecutorError", "LandingStats", "Perturbation", "SampleDraw", "SampleResult", "StepSample",
           "StepSummary", "SweepJob", "SweepResult", "draw_sample", "landing_stats", "perturbed_plan",
           "perturbed_task", "run_samples", "run_sweep", "sample_generator", "summarise", "wilson_interval"]

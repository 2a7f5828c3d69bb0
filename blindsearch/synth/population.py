"""Demonstrators as draws from a population, trials as draws from a demonstrator.

People differ (speed, caution, preferred direction, how long they pause) and the same
person varies between trials. A :class:`SubjectParams` is one person: a draw from the
population (:func:`draw_subject`); a :class:`~blindsearch.synth.demonstrator.Style` is
that person on one trial (:func:`draw_trial_style`): speeds scaled by a per-trial factor,
pause and hesitation times jittered, and, rarely, the other turn or the other risk
attitude than usual.

Population defaults (choices of this project; the paper only reports that most people
were risk-averse and some took the straight shot): 30 % of subjects risk-prone;
turn preference ccw / cw 50 / 50; speeds lognormal around 10 cm/s (a slow, careful blind
reach); corner pauses 0.3 to 1.2 s; odometry gain errors of a few percent, heading errors
of a few degrees and a drift of a few mm/s over a trial.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np

from blindsearch.synth.demonstrator import Style
from blindsearch.synth.world import OdometryNoise


@dataclass(frozen=True)
class PopulationParams:
    """Distribution of subjects (see the module docstring)."""

    p_risk_prone: float = 0.3
    p_ccw: float = 0.5
    speed_median: float = 0.10          # m/s, on the table
    speed_log_std: float = 0.15         # between subjects
    trial_speed_log_std: float = 0.08   # between trials of a subject
    p_flip_risk: float = 0.1            # a trial with the other risk attitude
    p_flip_turn: float = 0.15           # a trial with the other preferred turn
    corner_pause_range: tuple[float, float] = (0.3, 1.2)
    hesitate_rate_range: tuple[float, float] = (0.0, 0.15)
    recheck_prob_range: tuple[float, float] = (0.0, 0.35)
    confidence_range: tuple[float, float] = (0.6, 0.8)
    leave_distance_range: tuple[float, float] = (0.09, 0.14)
    tremor_range: tuple[float, float] = (0.001, 0.004)
    odometry_scale_std: float = 0.04
    odometry_yaw_std: float = 0.04      # rad
    odometry_white_std: float = 0.0005  # m per step
    odometry_bias_walk_range: tuple[float, float] = (0.0002, 0.001)


@dataclass(frozen=True)
class SubjectParams:
    """One person of the population: their usual style."""

    name: str
    style: Style

    def to_dict(self) -> dict:
        return {"name": self.name, **asdict(self.style)}


def draw_subject(index: int, rng: np.random.Generator,
                 pop: PopulationParams = PopulationParams()) -> SubjectParams:
    """Draw subject number ``index`` from the population."""
    def u(r: tuple[float, float]) -> float:
        return float(rng.uniform(*r))

    speed = pop.speed_median * float(np.exp(rng.normal(0.0, pop.speed_log_std)))
    style = Style(
        risk="prone" if rng.random() < pop.p_risk_prone else "averse",
        turn="ccw" if rng.random() < pop.p_ccw else "cw",
        turn_margin=u((0.05, 0.3)),
        speed_air=1.3 * speed,
        speed_surface=speed,
        speed_edge=0.9 * speed,
        speed_goal=speed,
        speed_jitter=u((0.05, 0.25)),
        tremor=u(pop.tremor_range),
        corner_pause=u(pop.corner_pause_range),
        hesitate_rate=u(pop.hesitate_rate_range),
        hesitate_time=u((0.2, 0.8)),
        recheck_prob=u(pop.recheck_prob_range),
        confidence=u(pop.confidence_range),
        leave_distance=u(pop.leave_distance_range),
        rim_inset=u((0.001, 0.004)),
        landing_inset=u((0.10, 0.16)),
        belief_noise=u((0.001, 0.002)),
        prior_margin=u((0.0, 0.03)),
        odometry=OdometryNoise(
            scale=float(rng.normal(0.0, pop.odometry_scale_std)),
            yaw=float(rng.normal(0.0, pop.odometry_yaw_std)),
            white_std=pop.odometry_white_std,
            bias_walk_std=u(pop.odometry_bias_walk_range),
        ),
    )
    return SubjectParams(f"S{index + 1:02d}", style)


def draw_trial_style(subject: SubjectParams, rng: np.random.Generator,
                     pop: PopulationParams = PopulationParams()) -> Style:
    """The subject's style on one trial: their usual one, varied."""
    s = subject.style
    k = float(np.exp(rng.normal(0.0, pop.trial_speed_log_std)))
    risk = s.risk
    if rng.random() < pop.p_flip_risk:
        risk = "prone" if risk == "averse" else "averse"
    turn = s.turn
    if rng.random() < pop.p_flip_turn:
        turn = "cw" if turn == "ccw" else "ccw"

    def jitter(v: float, rel: float = 0.2) -> float:
        return float(v * np.exp(rng.normal(0.0, rel)))

    o = s.odometry
    # Risk-prone searchers are impatient: half the corner pauses and hesitations.
    calm = 0.5 if risk == "prone" else 1.0
    return replace(
        s, risk=risk, turn=turn, hesitate_rate=s.hesitate_rate * calm,
        speed_air=s.speed_air * k, speed_surface=s.speed_surface * k,
        speed_edge=s.speed_edge * k, speed_goal=s.speed_goal * k,
        corner_pause=jitter(s.corner_pause) * calm, hesitate_time=jitter(s.hesitate_time),
        odometry=replace(o, scale=o.scale + float(rng.normal(0.0, 0.01)),
                         yaw=o.yaw + float(rng.normal(0.0, 0.01))),
    )

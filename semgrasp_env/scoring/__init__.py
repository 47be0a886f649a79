"""Scoring generated grasps by lift success: ``semgrasp-env score`` and :func:`score_grasps`.

Modules, one concept each:

- ``score``: :func:`score_grasps`, the whole run;
- ``results``: ``results.jsonl`` (append-only, resumable, crash-safe; error lines are
  retried by a rerun) and ``run.json``;
- ``lock``: one run per output folder at a time (``run.lock`` names its holder);
- ``summary``: success rates with Wilson 95 % intervals, by object / instruction / hand;
- ``report``: ``report.md`` (which grasps held and why not), ``grasps.csv``, PNG plots;
- ``pictures``: rendered frames at the reference and after the lift;
- ``physical``: penetration depth, intersection volume, simulation displacement;
- ``inside``: point-inside tests of MuJoCo collision geoms (for the intersection volume);
- ``policy``: the controller choice (scripted, shipped PPO policies, a PPO zip);
- ``envs``: the lift environment of each hand;
- ``episode``: one scored episode;
- ``worker`` / ``pool``: scoring chunks of grasps in one process / over processes;
- ``ray_pool``: the same chunks as Ray tasks on a cluster, objects and policies shipped
  with them (``backend="ray"``; Ray is optional: ``pip install semgrasp-env[ray]``).
"""

from __future__ import annotations

from semgrasp_env.scoring.physical import MetricsConfig, PhysicalMetrics, PhysicalProbe
from semgrasp_env.scoring.policy import best_policy, load_policy, resolve_policy
from semgrasp_env.scoring.results import ResultsError, ResultsStore
from semgrasp_env.scoring.score import score_grasps
from semgrasp_env.scoring.summary import summarize, wilson_interval

__all__ = [
    "MetricsConfig",
    "PhysicalMetrics",
    "PhysicalProbe",
    "ResultsError",
    "ResultsStore",
    "best_policy",
    "load_policy",
    "resolve_policy",
    "score_grasps",
    "summarize",
    "wilson_interval",
]

"""The paper's evaluation metrics (§V, Tables I and II) as pure functions over ``result.json`` dicts.

Definitions quoted from §V of the paper:

* **FS** — "Final Success (FS) quantifies the number of successful grasps of the target object"
  (out of the N trials of a scene; Table I reports "FS(/5)").
* **#GA** — "Grasp Attempts (#GA) counts the average number of grasp attempts required for each scene
  until the final target object is successfully grasped. If the target is not grasped by the end of the
  trial, this value is not recorded."
* **GSR** — "Grasp Success Rate (GSR) measures the overall success rate of grasping any objects
  throughout the entire trial."
* **AFSR, #AGA, AGSR** — "Average Final Success Rate (AFSR), Average Grasp Attempts (#AGA) and Average
  Grasp Success Rate (AGSR)": the per-scene figures averaged over the scenes (Table II).

Choices where the text leaves room (each is documented on its function):

* #GA averages over the successful trials only (the quoted sentence), so it is None when FS = 0.
* GSR pools a scene's trials: successful grasps of any object / all grasp attempts, in percent; None
  when no grasp was attempted in any trial.
* #AGA and AGSR average over the scenes where #GA / GSR is defined (a scene with no successful trial
  has no #GA and does not enter #AGA).

Each result dict needs the keys ``final_success``, ``grasp_attempts`` and ``grasp_successes``
(:class:`visograsp_bt.executive.result.RunResult`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

PERCENT = 100.0
"""Rates are reported in percent, as in the paper."""

Result = Mapping[str, Any]
"""One trial's ``result.json`` as a dict."""


@dataclass(frozen=True)
class SceneMetrics:
    """Table I figures of one (scene, tree) cell.

    Attributes:
        trials: N, the number of trials.
        final_success: FS, trials in which the target was finally grasped.
        grasp_attempts: #GA, mean grasp attempts over the successful trials (None when FS = 0).
        grasp_success_rate: GSR in percent (None when no grasp was attempted).

    """

    trials: int
    final_success: int
    grasp_attempts: float | None
    grasp_success_rate: float | None

    @property
    def final_success_rate(self) -> float | None:
        """FS / N in percent (None without trials)."""
        return PERCENT * self.final_success / self.trials if self.trials else None


@dataclass(frozen=True)
class TreeMetrics:
    """Table II figures of one tree over a set of scenes.

    Attributes:
        scenes: number of scenes averaged.
        afsr: AFSR, mean over scenes of FS / N, in percent (None without scenes).
        aga: #AGA, mean of #GA over the scenes where it is defined (None when it is nowhere).
        agsr: AGSR, mean of GSR over the scenes where it is defined, in percent (None when nowhere).

    """

    scenes: int
    afsr: float | None
    aga: float | None
    agsr: float | None


def final_success(results: Iterable[Result]) -> int:
    """FS: "the number of successful grasps of the target object" — trials whose target was finally held."""
    return sum(1 for r in results if r["final_success"])


def mean_grasp_attempts(results: Iterable[Result]) -> float | None:
    """#GA: mean grasp attempts of the trials whose target was grasped.

    §V: "the average number of grasp attempts required for each scene until the final target object is
    successfully grasped. If the target is not grasped by the end of the trial, this value is not recorded."

    Returns:
        The mean of ``grasp_attempts`` over the successful trials; None when no trial succeeded.

    """
    attempts = [r["grasp_attempts"] for r in results if r["final_success"]]
    return sum(attempts) / len(attempts) if attempts else None


def grasp_success_rate(results: Iterable[Result]) -> float | None:
    """GSR: "the overall success rate of grasping any objects throughout the entire trial".

    Pooled over the given trials: successful grasps of any object / all grasp attempts.

    Returns:
        The rate in percent; None when no grasp was attempted.

    """
    rows = list(results)
    attempts = sum(r["grasp_attempts"] for r in rows)
    successes = sum(r["grasp_successes"] for r in rows)
    return PERCENT * successes / attempts if attempts else None


def scene_metrics(results: Sequence[Result]) -> SceneMetrics:
    """FS, #GA and GSR of the trials of one scene with one tree (a Table I cell)."""
    return SceneMetrics(
        trials=len(results),
        final_success=final_success(results),
        grasp_attempts=mean_grasp_attempts(results),
        grasp_success_rate=grasp_success_rate(results),
    )


def _mean_defined(values: Iterable[float | None]) -> float | None:
    defined = [v for v in values if v is not None]
    return sum(defined) / len(defined) if defined else None


def tree_metrics(scenes: Iterable[SceneMetrics]) -> TreeMetrics:
    """AFSR, #AGA and AGSR of one tree (a Table II row): plain means over its scenes.

    AFSR averages FS / N over every scene. #AGA and AGSR average #GA and GSR over the scenes where those
    are defined (a scene where the target was never grasped has no #GA, and so does not pull #AGA up or
    down: read #AGA together with AFSR).
    """
    rows = list(scenes)
    return TreeMetrics(
        scenes=len(rows),
        afsr=_mean_defined(s.final_success_rate for s in rows),
        aga=_mean_defined(s.grasp_attempts for s in rows),
        agsr=_mean_defined(s.grasp_success_rate for s in rows),
    )

"""Stable-pose probabilities and stand checks by physics, on the owner's side.

Both run the TRUE part's physics body (:mod:`sim.body`) with the drop code of :mod:`sim.drop`;
the planning service never imports this module (nor sim), it only reads the probabilities and
stand flags that the upload package carries.

- :func:`drop_estimate`: the ``drops`` model of ``ppgp poses --model drops``. The part is
  dropped ``n`` times from uniformly random orientations (:func:`sim.drop.run_drops`), each
  rest pose matched to a quasi-static sink (:func:`sim.drop.pose_counts`); a pose's probability
  is its count / n, drops matching no sink are the ``unmatched`` count.
- :func:`stand_check`: each pose placed on the table and held (:func:`sim.drop.stand_test`).
"""

from __future__ import annotations

import numpy as np

from planner.owner.pose_file import PoseEstimate, StandCheck


def drop_estimate(part, body, poses: list, n: int, seed: int, height: float, settings=None,
                  workers: int = 1, density: float | None = None,
                  progress: bool = True) -> PoseEstimate:
    """The drops model's :class:`PoseEstimate` of ``part``.

    part : planner.owner.part.Part, the true part; body : its sim.body.PartBody
    poses : all sinks, as ``part_stable_poses(part)`` lists them (ids = indices)
    n, seed, height (m), workers, settings (sim.drop.DropSettings, default if None): as for
        ``ppgp drop``; the result does not depend on ``workers``
    density : kg/m^3 of the body, recorded in the model's ``body`` (None: not recorded)
    """
    from sim.drop import DropSettings, body_record, check_arguments, pose_counts, run_drops

    settings = DropSettings() if settings is None else settings
    check_arguments(n, seed, height, workers)
    results = run_drops(body, n, seed, height, settings, workers, progress)
    counts, unmatched, unsettled = pose_counts(results, poses, settings.tolerance_deg)
    model = {
        "name": "drops", "n": int(n), "seed": int(seed), "height": float(height),
        "settings": settings.record(),
        "body": body_record(body, density),
    }
    return PoseEstimate(poses, counts / float(n), model, counts, unmatched, unsettled)


def stand_check(body, estimate: PoseEstimate, ids, settings=None, workers: int = 1,
                progress: bool = True) -> StandCheck:
    """Place the poses ``ids`` (k,) int of ``estimate`` on the table, each for
    :data:`sim.drop.STAND_TIME` s, and record how far each tipped (:func:`sim.drop.stand_test`)."""
    from sim.drop import STAND_TILT_DEG, STAND_TIME, DropSettings, stand_test

    settings = DropSettings() if settings is None else settings
    ids = [int(k) for k in np.asarray(ids, dtype=int)]
    tilt = stand_test(body, [estimate.poses[k].T_table_part for k in ids], settings,
                      STAND_TIME, workers, progress)
    return StandCheck(dict(zip(ids, tilt.tolist())),
                      {"hold_time": STAND_TIME, "max_tilt_deg": STAND_TILT_DEG,
                       "settings": settings.record()})

"""The tracking verdict of a run: status ``lost_tracking``.

A run loses tracking at the first time t at which a joint's error
e_i = |delta_i - delta_ref_i| leaves its bound:

- from the verdict's start on
  (:func:`~chop_drake.analysis.windows.verdict_start`: ``settling_time``
  when the config sets it, else 10 s), the settled bound
  e_i <= ``config.max_tracking_error``;
- before it, during the start's transient, the start bound
  e_i <= e_i(0) + ``max_tracking_error``: the transient may take its time
  to close the initial error, but a joint thrown farther from its
  reference than it started (a whole turn of the shoulder from a 0.01 rad
  start) is lost there and then, even in a run too short to be settled.

:class:`TrackingVerdict` checks at the start and after every integrator
step (the simulation's monitor calls it), so ``stop_on_lost_tracking`` can
end the run there.
"""

import numpy as np

from chop_drake.analysis.windows import verdict_start

DEFINITION = (
    "lost: the first time t at which some joint's e = |delta - delta_ref| "
    "leaves its bound: from judged_from_s on, e > max_tracking_error_rad; "
    "before it (the start bound), e > initial_error_rad + "
    "max_tracking_error_rad (checked at the start and after every "
    "integrator step; the joint farthest beyond its bound at that step). "
    "judged_from_s: the config's settling_time, else 10 s; null: the run "
    "ended before it (only the start bound was checked)"
)


class TrackingVerdict:
    """Watches the joint error of a run of ``handles`` (DiagramHandles)
    for ``config``; :meth:`check` is called with the root context after
    every step."""

    def __init__(self, handles, config):
        self.threshold = float(config.max_tracking_error)
        self.start = verdict_start(config)
        self.stop = bool(config.stop_on_lost_tracking)
        names = getattr(handles.model, "joint_names", None) or ()
        self.names = tuple(names)
        self._n = handles.n
        self._systems = (handles.plant, handles.trajectory)
        self._state = handles.plant.GetOutputPort("state")
        self._reference = handles.trajectory.GetOutputPort("delta_ref")
        self._contexts = None
        self.judged = False
        self.lost = None
        self.initial = None
        self._start_bound = None

    def check(self, root_context, t):
        """True at the step where tracking is lost (once). The first call
        (the simulator's Initialize) records the initial error."""
        if self.lost is not None:
            return False
        if self._contexts is None:
            self._contexts = tuple(s.GetMyContextFromRoot(root_context)
                                   for s in self._systems)
        plant, trajectory = self._contexts
        error = np.abs(self._state.Eval(plant)[:self._n]
                       - self._reference.Eval(trajectory))
        if self.initial is None:
            self.initial = error.copy()
            self._start_bound = self.initial + self.threshold
        # The common case in one comparison (this runs after every
        # integrator step); a NaN error fails it and counts as beyond the
        # bound.
        if t >= self.start:
            settled = self.judged = True
            if error.max() <= self.threshold:
                return False
            bound = np.full(self._n, self.threshold)
        else:
            settled = False
            bound = self._start_bound
            if (error <= bound).all():
                return False
        excess = np.where(error <= bound, -np.inf,
                          np.nan_to_num(error - bound, nan=np.inf))
        joint = int(np.argmax(excess))
        self.lost = {
            "joint": joint,
            "name": self.names[joint] if joint < len(self.names) else None,
            "time_s": float(t),
            "error_rad": float(error[joint]),
            "bound_rad": float(bound[joint]),
            "phase": "settled" if settled else "start",
        }
        return True

    def reason(self):
        """The one line naming the joint and the time ("" when not
        lost)."""
        if self.lost is None:
            return ""
        lost = self.lost
        name = f" ({lost['name']})" if lost["name"] else ""
        if lost["phase"] == "settled":
            bound = f"max_tracking_error = {self.threshold:g} rad"
        else:
            e0 = lost["bound_rad"] - self.threshold
            bound = (f"its initial error {e0:.4g} + max_tracking_error "
                     f"{self.threshold:g} = {lost['bound_rad']:.4g} rad "
                     f"(the start bound, before t = {self.start:g} s)")
        return (
            f"lost tracking: joint {lost['joint']}{name} |delta - "
            f"delta_ref| = {lost['error_rad']:.4g} rad > {bound} at "
            f"t = {lost['time_s']:.4f} s"
            + ("; the run stopped there (stop_on_lost_tracking)"
               if self.stop else "")
        )

    def as_dict(self):
        """metrics.json's ``tracking``."""
        return {
            "max_tracking_error_rad": self.threshold,
            "judged_from_s": self.start if self.judged else None,
            "initial_error_rad": (None if self.initial is None
                                  else self.initial.tolist()),
            "lost": self.lost,
            "definition": DEFINITION,
        }


__all__ = ["TrackingVerdict"]

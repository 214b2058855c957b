"""MOBIL lane changing (paper Eqs 3-4, Table 2; Kesting et al. [48]).

The accelerations come from `idm_acceleration`, evaluated by the caller for
the ego and the two affected followers before and after the change.
"""

from __future__ import annotations

import numpy as np

POLITENESS = 0.2  # p, weight of the followers' acceleration changes [-] (Table 2)
CHANGE_THRESHOLD = 0.3  # Delta a_th, minimum net advantage of a change [m/s^2] (Table 2)
SAFE_DECEL = 4.0  # b_safe, the new follower may not have to brake harder than this [m/s^2] (Table 2)


def incentive(ego_gain, new_follower_change, old_follower_change, *, politeness=POLITENESS):
    """Left side of Eq 3: Delta a_ego + p (Delta a_f,new + Delta a_f,old) [m/s^2]."""
    return ego_gain + politeness * (new_follower_change + old_follower_change)


def is_safe(new_follower_accel_after, *, safe_decel=SAFE_DECEL):
    """Eq 4: will the new follower brake less than b_safe?"""
    return new_follower_accel_after > -safe_decel


def wants_change(gain, new_follower_accel_after, *, threshold=CHANGE_THRESHOLD, safe_decel=SAFE_DECEL):
    """Both MOBIL criteria (Eqs 3 and 4): the incentive `gain` (from `incentive`) beats the threshold
    and the new follower need not brake harder than b_safe; arrays broadcast.

    A missing follower contributes zero change to `gain`.
    """
    return (np.asarray(gain) > threshold) & is_safe(new_follower_accel_after, safe_decel=safe_decel)

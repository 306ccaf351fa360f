"""What the live viewer (:mod:`acrobot_mj.viz.live`, ``acrobot-mj view``) offers: its keys and the default push.
No MuJoCo: the CLI's parser reads it for its help and defaults."""

from __future__ import annotations

__all__ = ["KEYS", "PUSH_TORQUE", "PUSH_DURATION"]

#: the keys and what they do, as printed at start and shown by ``--help``
KEYS = (("space", "pause / resume"),
        ("R or backspace", "restart from the initial state (the controller is reset)"),
        ("up / down", "select the joint to push (shown on screen)"),
        ("right / left", "push the selected joint: a torque pulse, + or -"),
        ("Esc, [ ]", "free camera, the model's cameras (MuJoCo's keys; Tab and Shift-Tab show the panels)"))
#: default torque [N m] and length [s] of a push
PUSH_TORQUE = 5.0
PUSH_DURATION = 0.1

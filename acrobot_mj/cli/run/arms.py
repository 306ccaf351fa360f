"""The handler of ``acrobot-mj arms``: the built-in arms, and the TOML description of one (``--show NAME``)."""

from __future__ import annotations

from acrobot_mj.arm.builtin import ARMS
from acrobot_mj.arm.description import to_toml
from acrobot_mj.errors import ParameterError


def run(args) -> int:
    if args.show is not None:
        if args.show not in ARMS:
            raise ParameterError(f"no built-in arm {args.show!r}; built-in: {', '.join(ARMS)}")
        print(to_toml(ARMS[args.show]), end="")
        return 0
    width, joints = max(map(len, ARMS)), max(len("-".join(arm.joints)) for arm in ARMS.values())
    for name, arm in ARMS.items():
        print(f"{name:<{width}s}  {arm.n} links  {'-'.join(arm.joints):<{joints}s}  {arm.name}")
    return 0

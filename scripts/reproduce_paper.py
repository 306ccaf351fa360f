"""Reproduce the paper with the Python API: runs (23) and (26), figures, the claims table and the MP4.

    python scripts/reproduce_paper.py [OUT_DIR]      (default: results/)
"""

import sys

from acrobot_mj.viz import gl

gl.ensure_backend()  # the offscreen GL backend must be chosen before anything imports mujoco

from acrobot_mj.studies.reproduce import claims_markdown, reproduce, write_outputs  # noqa: E402


def main(out_dir: str = "results") -> None:
    rep = reproduce()
    for name, path in write_outputs(rep, out_dir, video=True).items():
        print(f"{name}: {path}")
    print(claims_markdown(rep))
    s = rep.run26.summary
    print(f"(26) switched at {s.switch_time:.4f} s (scipy reference: {rep.reference26.switch_time:.4f} s),"
          f" peak torque {s.peak_torque[0]:.1f} N m")


if __name__ == "__main__":
    main(*sys.argv[1:2])

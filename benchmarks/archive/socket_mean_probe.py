"""The read-out's socket on the demos' frames, one frame at a time against its mean over the episode so far.

    python benchmarks/learning/socket_mean_probe.py [--demo-dir runs/oracle-sft/demos]

What oracle_sft.py's ``readout-hold`` cell rests on (notebook §24.1): the socket does not move, so the mean of its
per-frame read-out over an episode's frames so far could read it better than one frame where the hand hides it.
Printed for the 10 demos (held out from the read-out's own seeds): the socket's xy error and the charger-to-socket
error, median and 90th percentile, all frames and within 30 mm of the socket, per frame and as the running mean.
"""
from __future__ import annotations

import argparse

import numpy as np

from oracle_sft import build

from rapolicy_ray.data.demos import column_numpy, read_demos


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--demo-dir", default="runs/oracle-sft/demos")
    args = ap.parse_args()
    policy, _ = build("plug-charger", "readout", 0, False)
    t = read_demos(args.demo_dir)
    enc = policy.encoder
    feats = enc.base.encode_arrays(column_numpy(t, "wrist_rgb"), column_numpy(t, "scene_rgb"),
                                   t.column("instruction").to_pylist())
    proprio, true, episode = column_numpy(t, "proprio"), column_numpy(t, "state"), column_numpy(t, "episode_id")
    frame = enc.readout.state(feats, proprio)
    mean = frame.copy()
    for e in np.unique(episode):
        rows = np.flatnonzero(episode == e)
        mean[rows, 6:10] = np.cumsum(frame[rows, 6:10], 0) / np.arange(1, len(rows) + 1)[:, None]
    near = 1000 * np.linalg.norm(true[:, 0:2] - true[:, 6:8], axis=1) < 30
    for label, pred in (("one frame", frame), ("mean over the episode so far", mean)):
        socket = 1000 * np.linalg.norm(pred[:, 6:8] - true[:, 6:8], axis=1)
        rel = 1000 * np.linalg.norm((pred[:, 0:2] - pred[:, 6:8]) - (true[:, 0:2] - true[:, 6:8]), axis=1)
        print(f"{label}: socket xy {np.median(socket):.1f} mm (near {np.median(socket[near]):.1f}); charger to "
              f"socket near {np.median(rel[near]):.1f} / {np.percentile(rel[near], 90):.1f} mm "
              f"({int(near.sum())} of {len(near)} frames near)")


if __name__ == "__main__":
    main()

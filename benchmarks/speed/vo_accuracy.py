"""Visual odometry against ground truth on a recorded log (prints figures).

    python -m benchmarks.speed.vo_accuracy LOG_DIR [--frames N] [--preset camera_only] [--translation residual]

Per frame: the VO speed and turn rate against the ground-truth speed |d(x, y)| / dt and
turn rate d(theta) / dt: correlation, sum ratio (estimated / true distance and turning), and
the median relative error of the distance travelled per 10 s window.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import sys  # noqa: E402

import numpy as np  # noqa: E402

from ratslam.config import load_config  # noqa: E402
from ratslam.visual_odometry import VisualOdometry  # noqa: E402


def measure(log_dir: str, frames: int, preset: str, translation: str | None) -> dict[str, float]:
    from sim.logs import LogReader

    over = {"visual_odometry": {"translation": translation}} if translation else None
    if translation == "residual" and preset == "camera_only":
        over["visual_odometry"]["vtrans_scaling"] = 10.0   # the preset's former calibration
    cfg = load_config(preset, overrides=over)
    reader = LogReader(log_dir, verify=False)
    gt = reader.groundtruth()
    vo = VisualOdometry(cfg.visual_odometry)
    est, t = [], []
    for i, f in enumerate(reader):
        if i >= frames:
            break
        dt = 1.0 if not t else float(f.t) - t[-1]
        est.append(vo.on_image(f.images[cfg.system.camera], dt))
        t.append(float(f.t))
    n = len(t)
    est = np.asarray(est[1:])
    dt = np.diff(np.asarray(t))
    v_gt = np.hypot(*np.diff(gt[:n, 1:3], axis=0).T) / dt
    yaw = np.unwrap(2.0 * np.arctan2(gt[:n, 6], gt[:n, 7]))
    w_gt = np.diff(yaw) / dt
    win = max(1, int(round(10.0 / float(np.median(dt)))))
    k = v_gt.size // win
    d_est = (est[: k * win, 0] * dt[: k * win]).reshape(k, win).sum(axis=1)
    d_gt = (v_gt[: k * win] * dt[: k * win]).reshape(k, win).sum(axis=1)
    ok = d_gt > 0.5
    return {
        "frames": n,
        "v_corr": float(np.corrcoef(est[:, 0], v_gt)[0, 1]),
        "v_sum_ratio": float(np.sum(est[:, 0] * dt) / np.sum(v_gt * dt)),
        "window_10s_distance_error": float(np.median(np.abs(d_est[ok] / d_gt[ok] - 1.0))) if ok.any() else float("nan"),
        "omega_corr": float(np.corrcoef(est[:, 1], w_gt)[0, 1]),
        "omega_abs_ratio": float(np.sum(np.abs(est[:, 1])) / np.sum(np.abs(w_gt))),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log", help="a ratsim log directory")
    p.add_argument("--frames", type=int, default=10 ** 9)
    p.add_argument("--preset", default="camera_only")
    p.add_argument("--translation", choices=("residual", "floor_flow"), default=None,
                   help="override the preset's translation method")
    args = p.parse_args(argv)
    m = measure(args.log, args.frames, args.preset, args.translation)
    print(f"{args.log} ({m['frames']} frames, preset {args.preset}, translation "
          f"{args.translation or 'from preset'}):")
    print(f"  speed: corr {m['v_corr']:+.3f} with ground truth, distance ratio {m['v_sum_ratio']:.3f}, "
          f"median error of the distance per 10 s {m['window_10s_distance_error']:.3f}")
    print(f"  turn rate: corr {m['omega_corr']:+.3f}, |turning| ratio {m['omega_abs_ratio']:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

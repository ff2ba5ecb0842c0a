"""MuJoCo worlds, the differential-drive robot, its sensors, ground truth and logs."""

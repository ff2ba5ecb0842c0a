"""Episode kinds: what one episode of a scenario runs and how it is scored.

``episodes`` (driving, mapping, the room-labelling and object-recognition entry points),
``slam_job`` (RatSLAM over a log, scored against ground truth), ``room_labeling``,
``delivery``, ``object_recognition``; :mod:`benchmarks.kinds.builtin` registers them with
the harness. Simulator and stack are imported inside the episode functions, so listing
scenarios stays cheap and free of OpenGL.
"""

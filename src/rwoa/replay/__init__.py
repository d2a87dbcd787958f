"""See a run: a 3D replay page, a video, and a live viewer (issue 14; docs/replay.md).

* :func:`rwoa.replay.html.write_replay`: one self-contained HTML page (MeshCat's viewer
  inlined) that plays one run, or several switchable ones (``rwoa paper``).
* :func:`rwoa.replay.video.write_video`: MP4 or GIF rendered offscreen with MuJoCo.
* :mod:`rwoa.replay.live`: ``rwoa run --view``, MeshCat's server while the episode runs.
* :mod:`rwoa.replay.frames`: what the three show, sampled from a run directory.

The heavy libraries (Pinocchio, MuJoCo, MeshCat) are imported inside the functions.
"""

"""The vision pipeline's stages, in the order a frame goes through them (the
pipeline, ``services/vision/pipeline.py``, only composes them; after ssl-vision's
plugin stack, each stage takes and gives plain data):

- ``candidates``: frame → rectangles where some colour is (a sparse-grid pass;
  also the windows around last frame's finds and around tracked robots' predictions);
- ``windows``: rectangles → non-overlapping windows inside the frame, each grown
  until the objects it holds fit, measured → ``Found``;
- ``components``: a frame and windows → each class's connected components per
  window (or over the whole frame, the baseline strategy) as ``Blob`` s;
- ``pairing``: rear and front patch blobs → ``PatchPair`` s (robots in pixels),
  named by id patches, with a confidence;
- ``rescue``: a patch no pair holds and what a specular spot left of its partner →
  ``PatchPair`` s;
- ``detections``: pairs → the tracker's ``Detection`` s in field millimetres (pose
  through ``field_mapping``, beside this package, confidence and id);
- then ``field_mapping``: goal and obstacles, pixels → field millimetres.

``blobs`` holds what they hand each other.
"""

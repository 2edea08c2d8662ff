"""Recordings: every run to MCAP, read back, and the views Foxglove draws (issue #14).

``views`` turns one bus message into what Foxglove reads (JSON with a JSON Schema made
from the msgspec Struct, ``foxglove.CompressedImage`` for frames, ``foxglove.SceneUpdate``
for poses); ``mcapfile`` writes and reads the files. The apps (record, replay, foxglove,
runfolder) are thin shells over these two.
"""

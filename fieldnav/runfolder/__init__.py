"""The run folder: movie, motion history, trace log, plots and summary of one run.

See recorder.py for the folder's contents; thesis 3.6.1.2 ("Capture") and chapter 4.
"""
from fieldnav.runfolder.recorder import TRACE_COLUMNS, RunRecorder

__all__ = ["RunRecorder", "TRACE_COLUMNS"]

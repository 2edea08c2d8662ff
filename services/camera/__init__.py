"""A real camera (device index, video file or stream URL) through OpenCV."""

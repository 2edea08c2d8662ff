"""Vision's tools beside the service: calibration, detection of one image, accuracy test set, benchmarks."""

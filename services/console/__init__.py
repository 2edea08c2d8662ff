"""The operator console: the thesis's GUI (3.6.1.2, figures 3.25-3.29) as a web page."""

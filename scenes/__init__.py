"""Scene files: the thesis experiments and the demo, named after the experiment they reproduce."""

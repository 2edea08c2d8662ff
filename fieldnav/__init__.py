"""fieldnav: overhead-camera potential-field navigation, distributed over Zenoh."""

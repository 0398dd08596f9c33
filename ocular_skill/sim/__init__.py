"""The built-in synthetic session: a person teaching and showing objects to a Kinect-like RGB-D camera."""

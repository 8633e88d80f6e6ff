"""State estimation: the vehicle attitude filter, the vehicle-clock offset, the target tracker.

Plain-float Kalman filters (filterpy's names and formulas, checked against filterpy in the tests;
filterpy itself is not imported here: it costs ~1 s and ~90 MB). Sans-I/O: times are passed in.
"""

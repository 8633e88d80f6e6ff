"""Ground-side tools for the arm: what a ground station knows of it and sends to it.

``view`` follows the arm from the messages a ground station hears (sans-I/O); ``mavproxy``
is the MAVProxy module (``module load payload``); ``teleop`` the terminal UI.
"""

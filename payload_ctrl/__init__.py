"""payload-ctrl: a MAVLink companion controller for a drone-mounted 3-joint arm.

The arm is the thesis's: three Dynamixel AX-12A servos on an STM32 board, an OpenGrab EPM v3
electro-permanent magnet at the end. Units are SI throughout (metres, radians, seconds).
"""

from payload_ctrl.errors import PayloadCtrlError

__all__ = ["PayloadCtrlError", "__version__"]
__version__ = "0.1.0"

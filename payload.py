"""MAVProxy's name for the payload-ctrl module: ``module load payload`` finds it here."""

from payload_ctrl.ground.mavproxy import PayloadModule, init

__all__ = ["PayloadModule", "init"]

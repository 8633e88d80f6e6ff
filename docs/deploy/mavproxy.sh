#!/bin/sh
# MAVProxy instead of mavlink-router: the same three links (docs/deploy/README.md).
# The autopilot on the Pi's UART at the flight controller's baud; payload-ctrl listening on
# udpin:127.0.0.1:14560; a ground station at GCS_IP (udp: = MAVProxy sends to it).
GCS_IP=${GCS_IP:-192.168.1.100}
exec mavproxy.py \
    --master=/dev/ttyAMA0,921600 \
    --out=udp:127.0.0.1:14560 \
    --out=udp:"$GCS_IP":14550 \
    --daemon --non-interactive --state-basedir=/var/lib/mavproxy

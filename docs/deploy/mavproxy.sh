#!/bin/sh
# MAVProxy instead of mavlink-router (docs/deploy/README.md, docs/operations.md step 7).
# Install: python3 -m venv /opt/mavproxy && /opt/mavproxy/bin/pip install MAVProxy==1.8.75
#          (then run this with PATH=/opt/mavproxy/bin:$PATH).
# The autopilot on the Pi's UART at the flight controller's baud; payload-ctrl gets its data on
# UDP 14560 and a ground station at GCS_IP on UDP 14550 (udp: = MAVProxy sends to it).
# MAVProxy is not a router: what arrives on an --out goes to the master only, never to another
# --out (process_mavlink() in MAVProxy/mavproxy.py), and the autopilot sends nothing back on the
# link it came from. So payload-ctrl listens on every interface,
#     mavlink.url = "udpin:0.0.0.0:14560"     (payload-ctrl.toml)
# and the ground station talks to the arm directly on <pi address>:14560 (a second link beside
# the autopilot's on 14550); payload-ctrl answers each peer it hears (docs/mavlink.md).
# --streamrate=-1: MAVProxy leaves the stream rates to ardupilot.param and payload-ctrl's
# SET_MESSAGE_INTERVAL (by default it asks every stream at 4 Hz, ATTITUDE too).
GCS_IP=${GCS_IP:-192.168.1.100}
exec mavproxy.py \
    --master=/dev/ttyAMA0,921600 \
    --out=udp:127.0.0.1:14560 \
    --out=udp:"$GCS_IP":14550 \
    --streamrate=-1 --daemon --non-interactive --default-modules= \
    --state-basedir=/var/lib/mavproxy

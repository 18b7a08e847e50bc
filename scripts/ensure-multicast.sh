#!/usr/bin/env bash
# Make sure LCM's UDP multicast works between processes on this machine (DELPHIS deploy, docs/deploy.md).
#
# The fleet talks on udpm://239.255.76.67:PORT?ttl=0: multicast with TTL 0, which never leaves the
# host but needs a route for 224.0.0.0/4. Most machines route it through their default interface; one
# without a default route (a container, CI) needs it on the loopback device, which only root can add:
#     ip link set lo multicast on
#     ip route add 224.0.0.0/4 dev lo
# This script checks first, changes nothing when multicast already works, and fails with the commands
# to run when it does not and it is not root.
set -euo pipefail

probe() {
  python3 - "$@" <<'PY'
import socket, struct, sys, os
group, port = "239.255.76.67", 7000 + os.getpid() % 2000
rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
rx.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
rx.bind(("", port))
try:
    rx.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP,
                  struct.pack("4s4s", socket.inet_aton(group), socket.inet_aton("0.0.0.0")))
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
    tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)
    tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
    rx.settimeout(1.0)
    tx.sendto(b"delphis-multicast-probe", (group, port))
    data, _ = rx.recvfrom(64)
    sys.exit(0 if data == b"delphis-multicast-probe" else 1)
except OSError as exc:
    print(f"ensure-multicast: probe failed: {exc}", file=sys.stderr)
    sys.exit(1)
PY
}

if probe 2>/dev/null; then
  exit 0
fi
if [ "$(id -u)" -ne 0 ]; then
  echo "ensure-multicast: UDP multicast between local processes does not work here, and changing routes needs root." >&2
  echo "ensure-multicast: run as root:  ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo" >&2
  exit 1
fi
echo "ensure-multicast: routing 224.0.0.0/4 via the loopback device" >&2
ip link set lo multicast on
ip route replace 224.0.0.0/4 dev lo
if ! probe; then
  echo "ensure-multicast: multicast still does not work after adding the loopback route; see docs/deploy.md" >&2
  exit 1
fi

#!/usr/bin/env bash
# Two hosts on one machine, for the tests of a loop across hosts: two
# network namespaces joined by a veth pair, and every command run on a side
# in a mount namespace of its own with a private /dev/shm and iceoryx2 root
# (/tmp/iceoryx2, and any directory listed in TWO_HOSTS_PRIVATE, separated
# by colons, such as a test domain's root), so that shared memory and
# iceoryx2's files cannot cross between the sides: only the network does.
# Needs root and iproute2.
#   two_hosts.sh up NAME           make NAME-rig (10.77.0.1) and NAME-op (10.77.0.2)
#   two_hosts.sh run NAME SIDE CMD run CMD on side rig or op
#   two_hosts.sh down NAME         stop every process of both sides, remove both
# NAME is at most 8 characters (it names the veth ends).
set -euo pipefail
cmd=${1:?usage: two_hosts.sh up|run|down NAME ...}
name=${2:?usage: two_hosts.sh up|run|down NAME ...}
[ ${#name} -le 8 ] || { echo "two_hosts.sh: NAME $name is longer than 8 characters" >&2; exit 2; }

ns() { echo "$name-$1"; }
addr() { case $1 in rig) echo 10.77.0.1 ;; op) echo 10.77.0.2 ;; *) echo "two_hosts.sh: side $1 is rig or op" >&2; exit 2 ;; esac; }

down() {
  for side in rig op; do
    if ip netns list | grep -qw "$(ns $side)"; then
      for pid in $(ip netns pids "$(ns $side)"); do kill "$pid" 2>/dev/null || true; done
      sleep 0.2
      for pid in $(ip netns pids "$(ns $side)"); do kill -9 "$pid" 2>/dev/null || true; done
      ip netns delete "$(ns $side)"
    fi
  done
  # The veth pair goes with its namespaces; this removes one left in the root.
  ip link delete "${name}r" 2>/dev/null || true
}

case $cmd in
  up)
    command -v ip >/dev/null || { echo "two_hosts.sh: ip is missing: apt-get install iproute2" >&2; exit 3; }
    [ "$(id -u)" = 0 ] || { echo "two_hosts.sh: needs root (network namespaces)" >&2; exit 3; }
    down
    ip netns add "$(ns rig)"
    ip netns add "$(ns op)"
    ip link add "${name}r" type veth peer name "${name}o"
    ip link set "${name}r" netns "$(ns rig)"
    ip link set "${name}o" netns "$(ns op)"
    for side in rig op; do
      dev="${name}${side:0:1}"
      ip -n "$(ns $side)" addr add "$(addr $side)/24" dev "$dev"
      ip -n "$(ns $side)" link set "$dev" up
      ip -n "$(ns $side)" link set lo up
    done
    ;;
  run)
    side=${3:?usage: two_hosts.sh run NAME rig|op CMD...}
    addr "$side" >/dev/null
    shift 3
    private="/tmp/iceoryx2${TWO_HOSTS_PRIVATE:+:$TWO_HOSTS_PRIVATE}"
    exec ip netns exec "$(ns $side)" unshare --mount --propagation private \
      sh -c 'mount -t tmpfs -o size=256m tmpfs /dev/shm || exit 4
             IFS=:; for d in $0; do mkdir -p "$d" && mount -t tmpfs tmpfs "$d" || exit 4; done
             unset IFS; exec "$@"' "$private" "$@"
    ;;
  down)
    down
    ;;
  *)
    echo "two_hosts.sh: unknown command $cmd" >&2
    exit 2
    ;;
esac

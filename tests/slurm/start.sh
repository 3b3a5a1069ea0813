#!/usr/bin/env bash
# Start a single-node Slurm cluster for this host, everything under one folder:
# munged, a private MariaDB (mariadbd) for slurmdbd, slurmdbd, slurmctld and slurmd.
#
#   tests/slurm/start.sh DIR [PARTITION]    # then: export SLURM_CONF=DIR/slurm.conf
#   tests/slurm/stop.sh DIR                 # stops exactly the daemons this started (DIR/run/*.pid)
#
# Node name from `hostname -s`, CPUs and memory from `slurmd -C`, one partition (default: ctrlexp).
# Keys, databases, state, spool, logs, sockets and pid files all live under DIR, and the daemons listen
# on free ports of 127.0.0.1: a system-wide munge, MariaDB or Slurm on this machine is left alone.
# Run as root (slurmd starts jobs as their users). Returns once `sinfo` shows the node idle and `sacct`
# answers; on failure prints the tails of the daemons' logs, stops what it started and exits 1.
# Needs: apt-get install slurm-wlm slurmdbd munge mariadb-server-core
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
dir="${1:?usage: start.sh DIR [PARTITION]}"
partition="${2:-ctrlexp}"
mkdir -p "$dir"
dir="$(cd "$dir" && pwd)"
for cmd in munged mungekey mariadbd slurmdbd slurmctld slurmd sinfo sacct; do
  command -v "$cmd" >/dev/null ||
    { echo "start.sh: $cmd not found (apt-get install slurm-wlm slurmdbd munge mariadb-server-core)" >&2; exit 1; }
done
[ "$(id -u)" = 0 ] || { echo "start.sh: must run as root (slurmd starts jobs as their users)" >&2; exit 1; }

fail() {
  echo "start.sh: $*" >&2
  for log in munged mariadbd slurmdbd slurmctld slurmd; do
    [ -f "$dir/log/$log.log" ] && { echo "--- $dir/log/$log.log" >&2; tail -n 15 "$dir/log/$log.log" >&2; }
  done
  "$here/stop.sh" "$dir" >&2 || true
  exit 1
}
# wait until a TCP port of 127.0.0.1 accepts connections
wait_port() {
  for _ in $(seq 1 120); do
    (exec 3<>"/dev/tcp/127.0.0.1/$1") 2>/dev/null && return 0
    sleep 0.25
  done
  return 1
}

mkdir -p "$dir"/{munge,db,state,spool,log,run}
chmod 700 "$dir/munge"
export SLURM_CONF="$dir/slurm.conf"  # slurmdbd reads slurmdbd.conf from the same folder

# four free ports: slurmctld, slurmd, slurmdbd, MariaDB
read -r ctld_port slurmd_port dbd_port db_port < <(python3 -c '
import socket
socks = [socket.socket() for _ in range(4)]
for s in socks:
    s.bind(("127.0.0.1", 0))
print(*(s.getsockname()[1] for s in socks))')
host="$(hostname -s)"
mkdir -p "$dir/spool/$host"
node="$(slurmd -C | head -n 1 | sed -e 's/^NodeName=[^ ]* //')"  # CPUs=... RealMemory=...
cpus="$(sed -n 's/.*CPUs=\([0-9]*\).*/\1/p' <<<"$node")"
mem="$(sed -n 's/.*RealMemory=\([0-9]*\).*/\1/p' <<<"$node")"
fill() {  # template -> file, the @NAMES@ replaced
  awk -v dir="$dir" -v host="$host" -v addr=127.0.0.1 -v user="$(id -un)" -v node="$node" \
      -v partition="$partition" -v ctld="$ctld_port" -v slurmd="$slurmd_port" -v dbd="$dbd_port" \
      -v db="$db_port" -v kill_wait="${KILL_WAIT:-5}" -v mem_per_cpu="$((mem / cpus))" '{
    gsub(/@DIR@/, dir); gsub(/@HOST@/, host); gsub(/@ADDR@/, addr); gsub(/@USER@/, user); gsub(/@NODE@/, node)
    gsub(/@PARTITION@/, partition); gsub(/@CTLD_PORT@/, ctld); gsub(/@SLURMD_PORT@/, slurmd)
    gsub(/@DBD_PORT@/, dbd); gsub(/@DB_PORT@/, db); gsub(/@KILL_WAIT@/, kill_wait)
    gsub(/@MEM_PER_CPU@/, mem_per_cpu); print }' "$here/$1.in" > "$dir/$1"
}
fill slurm.conf
fill slurmdbd.conf
chmod 600 "$dir/slurmdbd.conf"

# munge: a key of our own; socket, pid file and log under DIR
[ -f "$dir/munge/munge.key" ] || mungekey --create --keyfile="$dir/munge/munge.key"
chmod 400 "$dir/munge/munge.key"
munged --force --socket="$dir/munge/munge.socket.2" --key-file="$dir/munge/munge.key" \
  --pid-file="$dir/run/munged.pid" --log-file="$dir/log/munged.log" --seed-file="$dir/munge/munged.seed" ||
  fail "munged did not start"

# MariaDB for slurmdbd: an empty data folder, no grant tables, 127.0.0.1 only
setsid mariadbd --no-defaults --datadir="$dir/db" --socket="$dir/run/mariadbd.sock" --pid-file="$dir/run/mariadbd.pid" \
  --bind-address=127.0.0.1 --port="$db_port" --user=root --skip-grant-tables --skip-name-resolve \
  --innodb-buffer-pool-size=128M --innodb-lock-wait-timeout=900 --log-error="$dir/log/mariadbd.log" \
  </dev/null >/dev/null 2>&1 &
wait_port "$db_port" || fail "mariadbd did not start"
for _ in $(seq 1 40); do [ -s "$dir/run/mariadbd.pid" ] && break; sleep 0.25; done

slurmdbd || fail "slurmdbd did not start"
wait_port "$dbd_port" || fail "slurmdbd does not listen on port $dbd_port"
slurmctld -i || fail "slurmctld did not start"  # -i: ignore state an earlier run may have left in DIR
slurmd || fail "slurmd did not start"

# a daemon writes its pid file a moment after it forks (seen: slurmd's was not there yet at the first look, and a
# healthy cluster was reported stopped): only a pid file whose process is gone means a daemon has stopped
stopped() { [ -s "$dir/run/$1.pid" ] && ! kill -0 "$(cat "$dir/run/$1.pid")" 2>/dev/null; }
state=""
for _ in $(seq 1 120); do
  for daemon in munged mariadbd slurmdbd slurmctld slurmd; do
    if stopped "$daemon"; then fail "$daemon has stopped"; fi
  done
  state="$(timeout 5 sinfo -h -n "$host" -o '%T' 2>/dev/null || true)"
  if [ "$state" = idle ] && timeout 5 sacct -n -X >/dev/null 2>&1; then
    echo "Slurm $(sinfo -V | cut -d' ' -f2) up: node $host ($cpus CPUs, $mem MB) idle in partition $partition;" \
      "export SLURM_CONF=$SLURM_CONF"
    exit 0
  fi
  sleep 0.5
done
missing=""
for daemon in munged mariadbd slurmdbd slurmctld slurmd; do
  [ -s "$dir/run/$daemon.pid" ] || missing="$missing $daemon"
done
fail "node $host not idle or sacct not answering after 60 s (sinfo says: ${state:-nothing};" \
  "no pid file from:${missing:- none})"

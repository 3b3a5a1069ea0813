#!/usr/bin/env bash
# Stop the single-node Slurm cluster started by start.sh DIR: cancel its jobs, then end exactly the
# daemons named by DIR's pid files (slurmd, slurmctld, slurmdbd, mariadbd, munged), waiting until each is gone.
set -uo pipefail
dir="${1:?usage: stop.sh DIR}"
export SLURM_CONF="$dir/slurm.conf"

# a pid from a pid file is ours only while that process still has the daemon's name
# (a zombie, state Z, has ended: only its parent's reaping is left)
alive() {
  [ -n "$1" ] && [ "$(cat "/proc/$1/comm" 2>/dev/null)" = "$2" ] &&
    [ "$(sed -n 's/^State:[[:space:]]*\([A-Z]\).*/\1/p' "/proc/$1/status" 2>/dev/null)" != Z ]
}
pid_of() { [ -s "$dir/run/$1.pid" ] && tr -dc 0-9 < "$dir/run/$1.pid" || true; }

# jobs first, while slurmctld and slurmd can still end them (their slurmstepd are not daemons of ours)
if alive "$(pid_of slurmctld)" slurmctld && alive "$(pid_of slurmd)" slurmd; then
  scancel --quiet --partition="$(sed -n 's/^PartitionName=\([^ ]*\).*/\1/p' "$SLURM_CONF")" 2>/dev/null || true
  for _ in $(seq 1 60); do
    [ -z "$(squeue -h -o %i 2>/dev/null)" ] && break
    sleep 0.25
  done
fi

status=0
for daemon in slurmd slurmctld slurmdbd mariadbd munged; do
  pid="$(pid_of "$daemon")"
  alive "$pid" "$daemon" || continue
  kill -TERM "$pid"
  for _ in $(seq 1 60); do alive "$pid" "$daemon" || break; sleep 0.25; done
  if alive "$pid" "$daemon"; then
    kill -KILL "$pid" 2>/dev/null
    sleep 0.2
  fi
  alive "$pid" "$daemon" && { echo "stop.sh: $daemon ($pid) still running" >&2; status=1; }
done
exit $status

#!/usr/bin/env bash
# A real single-node Slurm runs deploy/slurm/granrheo-workers.sbatch: this test starts munged,
# slurmctld and slurmd itself (no systemd), a granrheo-server on loopback, submits a small
# sweep, submits the worker job array with README.md's own sbatch line (the block marked
# readme-test: slurm), and checks that the sweep completed through the array alone (no other
# worker exists) with a result row per grid point. Then it cancels an array mid-job: the
# worker must get Slurm's SIGTERM, hand its job back, and a new array must finish it.
#
# Usage: slurm_test.sh SERVER_BIN WORKER_BIN CLI_BIN SOURCE_DIR
# Requires root (slurmd and munged) and the packages slurmctld slurmd slurm-client munge;
# without them it exits 77, which ctest reports as SKIPPED with the reason printed. Uses
# Slurm's default ports 6817/6818, so at most one such test per machine at a time.
set -euo pipefail

# Absolute paths: the array's tasks run in another folder.
server_bin=$(realpath -m "$1")
worker_bin=$(realpath -m "$2")
cli_bin=$(realpath -m "$3")
source_dir=$(realpath -m "$4")

skip() {
  echo "SKIPPED: $*"
  exit 77
}
fail() {
  echo "FAILED: $*" >&2
  exit 1
}

for binary in "${server_bin}" "${worker_bin}" "${cli_bin}"; do
  [[ -x "${binary}" ]] || skip "${binary} is not built"
done
[[ $(id -u) -eq 0 ]] || skip "starting slurmd and munged needs root"
for command in slurmctld slurmd munged munge unmunge sbatch scontrol sinfo scancel setpriv; do
  command -v "${command}" >/dev/null ||
    skip "${command} not found: install slurmctld slurmd slurm-client munge (scripts/install-deps.sh)"
done
for port in 6817 6818; do
  if (exec 3<>"/dev/tcp/127.0.0.1/${port}") 2>/dev/null; then
    skip "port ${port} is taken: a Slurm daemon already runs on this machine"
  fi
done

scratch=$(mktemp -d /tmp/granrheo-slurm-test.XXXXXX)
chmod 0755 "${scratch}"
host=$(hostname -s)
munged_pid=""
slurmctld_pid=""
slurmd_pid=""
server_pid=""
job_id=""

# A process is alive when it exists and is not a zombie: PID 1 here may not reap orphans, so
# `kill -0` alone would see stopped daemons as running.
is_alive() {
  local state
  state=$(awk '{print $3}' "/proc/$1/stat" 2>/dev/null) || return 1
  [[ -n "${state}" && "${state}" != Z ]]
}

stop_process() {
  local pid=$1
  [[ -n "${pid}" ]] || return 0
  kill -TERM "${pid}" 2>/dev/null || true
  for _ in $(seq 100); do
    is_alive "${pid}" || break
    sleep 0.1
  done
  if is_alive "${pid}"; then
    kill -KILL "${pid}" 2>/dev/null || true
  fi
  wait "${pid}" 2>/dev/null || true
}

show_logs() {
  local log
  for log in "${scratch}"/*.log "${scratch}"/*.out; do
    [[ -f "${log}" ]] || continue
    echo "----- ${log} (last 30 lines)"
    tail -n 30 "${log}"
  done
}

cleanup() {
  local status=$?
  set +e
  if [[ -n "${job_id}" ]]; then
    scancel "${job_id}" 2>/dev/null
  fi
  stop_process "${server_pid}"
  stop_process "${slurmd_pid}"
  stop_process "${slurmctld_pid}"
  stop_process "${munged_pid}"
  # Workers that slurmd started are no children of this script: end any left (by PID) that
  # still point at this test's server.
  local proc
  for proc in /proc/[0-9]*; do
    if [[ -r "${proc}/cmdline" ]] && tr '\0' ' ' <"${proc}/cmdline" 2>/dev/null |
      grep -q -- "--server 127.0.0.1:${server_port:-none} "; then
      is_alive "${proc#/proc/}" && kill -KILL "${proc#/proc/}" 2>/dev/null
    fi
  done
  if ((status != 0 && status != 77)); then
    show_logs
    echo "logs kept in ${scratch}"
  else
    rm -rf "${scratch}"
  fi
  exit "${status}"
}
trap cleanup EXIT

# Waits up to $1 seconds for the command after it to succeed.
wait_for() {
  local seconds=$1
  shift
  local deadline=$((SECONDS + seconds))
  until "$@" >/dev/null 2>&1; do
    ((SECONDS < deadline)) || return 1
    sleep 0.2
  done
}

# munge: reuse a running munged, otherwise start one as user munge. Its runtime folder is
# normally made by systemd.
if ! (munge -n | unmunge) >/dev/null 2>&1; then
  mkdir -p /run/munge
  chown munge:munge /run/munge
  chmod 0755 /run/munge
  if [[ ! -f /etc/munge/munge.key ]]; then
    mungekey --create --keyfile=/etc/munge/munge.key
    chown munge:munge /etc/munge/munge.key
    chmod 0400 /etc/munge/munge.key
  fi
  setpriv --reuid=munge --regid=munge --init-groups munged --foreground \
    --log-file="${scratch}/munged.log" >"${scratch}/munged-stdout.log" 2>&1 &
  munged_pid=$!
  wait_for 15 bash -c 'munge -n | unmunge' || fail "munged did not start"
fi

cpus=$(slurmd -C | sed -n 's/.*CPUs=\([0-9]*\).*/\1/p' | head -n1)
[[ -n "${cpus}" ]] || fail "slurmd -C reported no CPUs"
mkdir -p "${scratch}/state" "${scratch}/spool"
export SLURM_CONF="${scratch}/slurm.conf"
cat >"${SLURM_CONF}" <<CONF
ClusterName=granrheo-test
SlurmctldHost=${host}(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
StateSaveLocation=${scratch}/state
SlurmdSpoolDir=${scratch}/spool
SlurmctldPidFile=${scratch}/slurmctld.pid
SlurmdPidFile=${scratch}/slurmd.pid
SlurmctldLogFile=${scratch}/slurmctld.log
SlurmdLogFile=${scratch}/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
MpiDefault=none
ReturnToService=2
NodeName=${host} NodeAddr=127.0.0.1 CPUs=${cpus} State=UNKNOWN
PartitionName=test Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF

slurmctld -D -f "${SLURM_CONF}" >"${scratch}/slurmctld-stdout.log" 2>&1 &
slurmctld_pid=$!
wait_for 30 bash -c 'scontrol ping | grep -q UP' || fail "slurmctld did not come up"
slurmd -D -f "${SLURM_CONF}" >"${scratch}/slurmd-stdout.log" 2>&1 &
slurmd_pid=$!
# shellcheck disable=SC2016  # expanded by the inner bash, on every try
wait_for 30 bash -c '[[ $(sinfo -h -o %t) == idle ]]' || fail "the node did not become idle"
echo "slurm: node ${host} idle with ${cpus} CPUs"

# The server, with tokens in files only this user can read.
umask 077
od -An -N16 -tx1 /dev/urandom | tr -d ' \n' >"${scratch}/client.token"
od -An -N16 -tx1 /dev/urandom | tr -d ' \n' >"${scratch}/worker.token"
server_port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
server_address="127.0.0.1:${server_port}"
"${server_bin}" --db "${scratch}/granrheo.db" --listen "${server_address}" \
  --client-token-file "${scratch}/client.token" --worker-token-file "${scratch}/worker.token" \
  >"${scratch}/server.log" 2>&1 &
server_pid=$!
cli() {
  local subcommand=$1
  shift
  "${cli_bin}" "${subcommand}" --server "${server_address}" \
    --token-file "${scratch}/client.token" "$@"
}
wait_for 30 cli status || fail "granrheo-server did not answer on ${server_address}"

sweep=$(cli submit --name slurm-test --mu 0.1,1 --gamma0 1e-2 --samples 1 --N 64 \
  --omega 0.1 --cycles 2)
[[ -n "${sweep}" ]] || fail "granrheo submit printed no sweep id"
echo "granrheo: submitted sweep ${sweep}"

# README.md's block, run as a user would: from a folder with deploy/ in it, with the
# environment it names exported and granrheo-worker on PATH. Its tasks write their output
# files here.
readme_block=$(awk '/^<!-- readme-test: slurm -->$/ { marked = 1; next }
  marked && /^```sh$/ { inside = 1; next }
  inside && /^```$/ { exit }
  inside { print }' "${source_dir}/README.md")
[[ -n "${readme_block}" ]] || fail "README.md has no block marked readme-test: slurm"
echo "README.md's Slurm block: ${readme_block}"
ln -s "${source_dir}/deploy" "${scratch}/deploy"
submitted=$(cd "${scratch}" &&
  env GRANRHEO_SERVER="${server_address}" GRANRHEO_TOKEN_FILE="${scratch}/worker.token" \
    PATH="$(dirname "${worker_bin}"):${PATH}" bash -euo pipefail -c "${readme_block}")
echo "${submitted}"
job_id=$(sed -n 's/^Submitted batch job \([0-9]*\)$/\1/p' <<<"${submitted}")
[[ -n "${job_id}" ]] || fail "README.md's sbatch line submitted no job"
echo "slurm: submitted worker array ${job_id}"
wait_for 300 bash -c "! squeue -h -j ${job_id} | grep -q ." ||
  fail "the worker array ${job_id} did not finish within 300 s"

# The states of an array's tasks, one line each, while slurmctld remembers the job.
array_states() {
  scontrol show job "$1" | sed -n 's/.*JobState=\([A-Z_]*\).*/\1/p'
}
# A count of `granrheo status SWEEP` (queued, leased, done, cycles_done, ...), as an integer.
sweep_field() {
  cli status "$1" --format json |
    python3 -c "import json, sys; print(int(json.load(sys.stdin)[0]['$2']))"
}

states=$(array_states "${job_id}")
echo "slurm: array task states: $(sort <<<"${states}" | uniq -c | tr -s ' \n' ' ')"
if grep -q -v COMPLETED <<<"${states}"; then
  fail "not every array task COMPLETED"
fi

timeout 60 "${cli_bin}" watch "${sweep}" --server "${server_address}" \
  --token-file "${scratch}/client.token" || fail "granrheo watch ${sweep} did not report success"
results=$(cli results "${sweep}" --format json)
echo "${results}"
python3 - "${results}" <<'PY' || fail "the results of ${sweep} are not two complete rows"
import json, math, sys
rows = json.loads(sys.argv[1])
assert len(rows) == 2, f"expected 2 rows (mu 0.1 and 1), got {len(rows)}"
assert sorted(round(row["mu"], 6) for row in rows) == [0.1, 1.0], rows
for row in rows:
    assert row["samples"] == 1, row
    assert math.isfinite(row["storage_modulus"]) and row["storage_modulus"] > 0, row
PY
echo "slurm_test: sweep ${sweep} completed through Slurm array ${job_id}"

# SIGTERM from Slurm: a task cancelled mid-job must checkpoint and hand its job back (queued
# again at once, long before its 60 s lease would expire), and a new array finishes it.
long_sweep=$(cli submit --name slurm-sigterm --mu 0.5 --gamma0 1e-2 --samples 1 --N 256 \
  --omega 1e-3 --cycles 3)
sbatch_flags=(--parsable --array=0-0 --output="${scratch}/sigterm-%A_%a.out"
  --export="ALL,GRANRHEO_SERVER=${server_address},GRANRHEO_TOKEN_FILE=${scratch}/worker.token,GRANRHEO_WORKER=${worker_bin}")
job_id=$(sbatch "${sbatch_flags[@]}" "${source_dir}/deploy/slurm/granrheo-workers.sbatch")
cycles_done() { (($(sweep_field "${long_sweep}" cycles_done) >= 1)); }
wait_for 120 cycles_done || fail "sweep ${long_sweep} finished no cycle on array ${job_id}"
scancel "${job_id}"
wait_for 60 bash -c "! squeue -h -j ${job_id} | grep -q ." ||
  fail "the cancelled array ${job_id} did not end within 60 s"
grep -q "signal 15" "${scratch}"/sigterm-*.out ||
  fail "the worker of array ${job_id} never saw SIGTERM"
if [[ $(sweep_field "${long_sweep}" leased) != 0 || $(sweep_field "${long_sweep}" queued) != 1 ]]; then
  fail "after SIGTERM the job of sweep ${long_sweep} is not back in the queue"
fi
echo "slurm: scancel handed the job back after $(sweep_field "${long_sweep}" cycles_done) cycle(s)"
job_id=$(sbatch "${sbatch_flags[@]}" "${source_dir}/deploy/slurm/granrheo-workers.sbatch")
timeout 300 "${cli_bin}" watch "${long_sweep}" --server "${server_address}" \
  --token-file "${scratch}/client.token" || fail "sweep ${long_sweep} did not finish after the resume"
echo "slurm_test: sweep ${long_sweep} survived scancel and finished on array ${job_id}"

#!/usr/bin/env bash
# The service across real network stacks: the server, two workers and a client each in their
# own network namespace, joined by veth pairs to a bridge in the server's namespace, talking
# TLS to a certificate for the server's address. Checks:
#   1. a worker's link cut mid-job and restored after its lease expired: the job is requeued
#      and finished by the other worker, the cut-off worker's late reports are refused,
#      nothing is stored twice, and the cycles are bit-equal to `granrheo run`;
#   2. the server's link cut while a client watches and workers report: the watch ends with
#      a clear "server unreachable" (exit 4), the workers back off and the sweep completes
#      once the link is back;
#   3. a plaintext client is refused by the TLS server, and a server on a non-loopback address
#      without TLS refuses to start.
# Every namespace and link it makes is removed at exit, also on failure. Traffic goes only to
# addresses of these namespaces.
#
# Usage: netns_test.sh GRANRHEO GRANRHEO_SERVER GRANRHEO_WORKER
# Exit 0 passed, 77 skipped (reason printed: not root, no `ip`, namespaces not allowed), else
# failed.
set -euo pipefail

client_bin=$1
server_bin=$2
worker_bin=$3

skip() {
  echo "SKIPPED: $*"
  exit 77
}
fail() {
  echo "FAILED: $*" >&2
  exit 1
}
for binary in "${client_bin}" "${server_bin}" "${worker_bin}"; do
  [[ -x "${binary}" ]] || skip "${binary} is not built"
done
[[ $(id -u) -eq 0 ]] || skip "network namespaces need root"
command -v ip >/dev/null || skip "no ip command (iproute2)"
command -v openssl >/dev/null || skip "no openssl to make the server certificate"
command -v sqlite3 >/dev/null || skip "no sqlite3 to read the database"

# Names and a /24 unique to this run.
run=$$
octet=$((30 + run % 200))
net=10.250.${octet}
ns_server=grS${run}
ns_a=grA${run}
ns_b=grB${run}
ns_client=grC${run}
work=$(mktemp -d)
made_namespaces=()
children=()

cleanup() {
  local status=$?
  for pid in "${children[@]}"; do kill -9 "${pid}" 2>/dev/null || true; done
  for pid in "${children[@]}"; do wait "${pid}" 2>/dev/null || true; done
  # Whatever still runs inside a namespace (a namespace outlives `ip netns del` while a
  # process is in it), then the namespaces.
  for ns in "${made_namespaces[@]}"; do
    ip netns pids "${ns}" 2>/dev/null | xargs -r kill -9 2>/dev/null || true
    ip netns del "${ns}" 2>/dev/null || true
  done
  if ((status != 0 && status != 77)); then
    for log in "${work}"/*.log; do
      [[ -f "${log}" ]] || continue
      echo "--- ${log##*/} (last 30 lines)"
      tail -n 30 "${log}"
    done
  fi
  rm -rf "${work}"
}
trap cleanup EXIT

ip netns add "${ns_server}" 2>/dev/null || skip "cannot create network namespaces here"
made_namespaces+=("${ns_server}")
for ns in "${ns_a}" "${ns_b}" "${ns_client}"; do
  ip netns add "${ns}"
  made_namespaces+=("${ns}")
done
ip -n "${ns_server}" link set lo up
ip -n "${ns_server}" link add br0 type bridge
ip -n "${ns_server}" addr add "${net}.1/24" dev br0
ip -n "${ns_server}" link set br0 up
host=2
declare -A peer_link
for ns in "${ns_a}" "${ns_b}" "${ns_client}"; do
  # The veth pair is made inside the namespaces: nothing appears on the machine's own stack.
  ip -n "${ns_server}" link add "s${ns}" type veth peer name "p${ns}" netns "${ns}"
  ip -n "${ns_server}" link set "s${ns}" master br0 up
  ip -n "${ns}" addr add "${net}.${host}/24" dev "p${ns}"
  ip -n "${ns}" link set "p${ns}" up
  ip -n "${ns}" link set lo up
  peer_link[${ns}]="p${ns}"
  host=$((host + 1))
done
address="${net}.1:50051"

umask 077
od -An -N16 -tx1 /dev/urandom | tr -d ' \n' >"${work}/client.token"
od -An -N16 -tx1 /dev/urandom | tr -d ' \n' >"${work}/worker.token"
openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj "/CN=granrheo-netns-test" \
  -addext "subjectAltName=IP:${net}.1" -keyout "${work}/key.pem" -out "${work}/cert.pem" \
  >/dev/null 2>&1 || fail "openssl could not make the certificate"

in_ns() {
  local ns=$1
  shift
  ip netns exec "${ns}" "$@"
}
client() {
  in_ns "${ns_client}" "${client_bin}" "$@" --server "${address}" \
    --token-file "${work}/client.token" --tls-ca "${work}/cert.pem"
}
# Background programs start through `ip netns exec` itself, not a shell function: it execs the
# program in place, so $! is the program's pid and the cleanup's kill reaches it.
start_worker() {
  local ns=$1 name=$2
  ip netns exec "${ns}" "${worker_bin}" --server "${address}" --token-file "${work}/worker.token" \
    --tls-ca "${work}/cert.pem" --jobs 1 --checkpoint-every 1 --worker-id "${name}" \
    >"${work}/${name}.log" 2>&1 &
  children+=($!)
}
db_query() { sqlite3 -cmd ".timeout 5000" "${work}/granrheo.db" "$1"; }
# query_is SQL OP VALUE: the query's single value compared with [[ ... ]] (OP: -ge, -eq, ==).
query_is() {
  local value
  value=$(db_query "$1")
  case $2 in
    -ge) [[ ${value} -ge $3 ]] ;;
    -eq) [[ ${value} -eq $3 ]] ;;
    *) [[ ${value} == "$3" ]] ;;
  esac
}
not_running() { ! kill -0 "$1" 2>/dev/null; }
# wait_until SECONDS WHAT COMMAND...: runs COMMAND every 0.2 s until it succeeds.
wait_until() {
  local seconds=$1 what=$2
  shift 2
  local deadline=$((SECONDS + seconds))
  until "$@" >/dev/null 2>&1; do
    ((SECONDS < deadline)) || fail "timed out after ${seconds} s waiting for ${what}"
    sleep 0.2
  done
}

# 3b. No TLS on a non-loopback address: refused at start.
if in_ns "${ns_server}" "${server_bin}" --db "${work}/refused.db" --listen "${address}" \
  --client-token-file "${work}/client.token" --worker-token-file "${work}/worker.token" \
  >"${work}/plaintext-server.log" 2>&1; then
  fail "a server without TLS started on ${address}"
fi
echo "ok: a plaintext server on ${address} refuses to start"

ip netns exec "${ns_server}" "${server_bin}" --db "${work}/granrheo.db" --listen "${address}" \
  --client-token-file "${work}/client.token" --worker-token-file "${work}/worker.token" \
  --tls-cert "${work}/cert.pem" --tls-key "${work}/key.pem" --lease-seconds 3 \
  >"${work}/server.log" 2>&1 &
children+=($!)
wait_until 30 "the server to answer over TLS" client status

# 3a. A plaintext client against the TLS server.
if in_ns "${ns_client}" "${client_bin}" status --server "${address}" \
  --token-file "${work}/client.token" >"${work}/plaintext-client.log" 2>&1; then
  fail "a plaintext client was served by the TLS server"
fi
echo "ok: a plaintext client is refused by the TLS server"

# 1. A worker cut off mid-job.
# About 0.3 s a cycle on one core: long enough to cut a link mid-job.
protocol=(--N 256 --omega 0.01 --cycles 24)
sweep=$(client submit --mu 0.5 --gamma0 0.01 "${protocol[@]}" --name cut-worker)
start_worker "${ns_a}" worker-a
wait_until 120 "worker-a to store 4 cycles" query_is "SELECT count(*) FROM cycles" -ge 4
ip -n "${ns_a}" link set "${peer_link[${ns_a}]}" down
cut_at=$(db_query "SELECT count(*) FROM cycles")
echo "worker-a cut off after ${cut_at} stored cycles"
start_worker "${ns_b}" worker-b
wait_until 60 "worker-b to take the job over" \
  query_is "SELECT lease_owner FROM jobs WHERE id = 1" == worker-b
ip -n "${ns_a}" link set "${peer_link[${ns_a}]}" up
wait_until 180 "the job to finish" query_is "SELECT state FROM jobs WHERE id = 1" == "done"
wait_until 90 "worker-a's late report to be refused" grep -q "lease lost" "${work}/worker-a.log"
[[ $(db_query "SELECT count(*) FROM cycles WHERE job_id = 1") -eq 24 ]] ||
  fail "expected 24 cycle rows"
[[ $(db_query "SELECT attempts FROM jobs WHERE id = 1") -eq 2 ]] ||
  fail "expected the job to be leased twice (attempts 2)"
grep -q "refused" "${work}/server.log" || fail "the server did not log the refused late report"
client cycles "${sweep}" --mu 0.5 --gamma0 0.01 --format json >"${work}/service.json"
in_ns "${ns_client}" "${client_bin}" run --mu 0.5 --gamma0 0.01 "${protocol[@]}" --format json \
  --quiet >"${work}/local.json"
python3 - "${work}/service.json" "${work}/local.json" <<'EOF'
import json, sys
service = json.load(open(sys.argv[1]))
local = json.load(open(sys.argv[2]))
rows = service["cycles"] if isinstance(service, dict) else service
fields = ["storage_modulus", "loss_modulus", "loop_area", "dr", "work", "contacts", "pressure"]
assert len(rows) == len(local["cycles"]) == 24, (len(rows), len(local["cycles"]))
for stored, computed in zip(rows, local["cycles"]):
    for field in fields:
        if stored[field] != computed[field]:
            sys.exit(f"cycle {stored['cycle']}: {field} {stored[field]!r} != {computed[field]!r}")
print("ok: the requeued job's 24 cycles are bit-equal to granrheo run")
EOF
echo "ok: worker-a's late report was refused; the job was finished by worker-b once, 24 rows"

# 2. The server's link cut under a watching client and two reporting workers.
sweep=$(client submit --mu 0.6,0.7 --gamma0 0.01 "${protocol[@]}" --name cut-server)
client watch "${sweep}" >"${work}/watch.log" 2>&1 &
watch_pid=$!
wait_until 120 "both workers to report on the second sweep" \
  query_is "SELECT count(DISTINCT job_id) FROM cycles WHERE job_id > 1" -ge 2
ip -n "${ns_server}" link set br0 down
wait_until 60 "the watch to notice the dead link" not_running "${watch_pid}"
watch_status=0
wait "${watch_pid}" || watch_status=$?
[[ ${watch_status} -eq 4 ]] || fail "the watch ended with exit ${watch_status}, not 4 (unavailable)"
grep -q "server unreachable" "${work}/watch.log" || fail "the watch did not say the server is unreachable"
echo "ok: the watch ended with exit 4: $(grep -m1 'server unreachable' "${work}/watch.log")"
sleep 2
ip -n "${ns_server}" link set br0 up
wait_until 240 "the second sweep to finish after the link came back" \
  query_is "SELECT count(*) FROM jobs WHERE id > 1 AND state = 'done'" -eq 2
grep -q "retrying" "${work}/worker-a.log" "${work}/worker-b.log" ||
  fail "no worker backed off while the server was cut off"
[[ $(db_query "SELECT count(*) FROM cycles WHERE job_id > 1") -eq 48 ]] ||
  fail "expected 48 cycle rows in the second sweep"
echo "ok: the workers backed off and finished the second sweep (48 rows) after the cut"
echo "netns_test: passed"

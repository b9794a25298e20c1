#!/bin/bash
# granrheo workers on Slurm: each task of this job array runs one granrheo-worker pointed at a
# granrheo-server, working through the queue until it is empty (--exit-when-idle).
#
#   sbatch --array=0-15 --export=ALL,GRANRHEO_SERVER=head:50051 \
#     deploy/slurm/granrheo-workers.sbatch
#
# Requires (in the submitting environment, exported to the tasks):
#   GRANRHEO_SERVER      host:port of the server, reachable from the compute nodes
#   GRANRHEO_TOKEN_FILE  worker token file readable on the nodes, mode 0600
#                        (default: ~/.config/granrheo/worker.token); the token itself never
#                        appears on a command line
#   GRANRHEO_TLS_CA      (optional) PEM file of the CA that signed the server's certificate;
#                        required by the server for any address beyond loopback
#   GRANRHEO_WORKER      (optional) path of granrheo-worker (default: the one on PATH)
# Each task runs --cpus-per-task jobs at once. Sixty seconds before the time limit Slurm sends
# SIGTERM: the worker checkpoints its running jobs and hands them back to the queue, so
# another task (or a later array) resumes them from the checkpoint.
#SBATCH --job-name=granrheo-workers
#SBATCH --array=0-3
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --time=04:00:00
#SBATCH --signal=TERM@60
#SBATCH --output=granrheo-workers-%A_%a.out
set -euo pipefail

: "${GRANRHEO_SERVER:?set GRANRHEO_SERVER=host:port of the granrheo-server}"
token_file=${GRANRHEO_TOKEN_FILE:-${HOME}/.config/granrheo/worker.token}
if [[ ! -r "${token_file}" ]]; then
  echo "granrheo-workers: cannot read the worker token file ${token_file}" \
    "(set GRANRHEO_TOKEN_FILE)" >&2
  exit 2
fi
if [[ -n "$(find "${token_file}" -perm /077)" ]]; then
  echo "granrheo-workers: ${token_file} is readable by others; chmod 600 it" >&2
  exit 2
fi
worker=${GRANRHEO_WORKER:-$(command -v granrheo-worker || true)}
if [[ ! -x "${worker}" ]]; then
  echo "granrheo-workers: granrheo-worker not found; put it on PATH or set GRANRHEO_WORKER" >&2
  exit 2
fi

worker_flags=(--server "${GRANRHEO_SERVER}" --token-file "${token_file}"
  --jobs "${SLURM_CPUS_PER_TASK:-1}" --exit-when-idle
  --worker-id "slurm-${SLURM_ARRAY_JOB_ID:-${SLURM_JOB_ID}}-${SLURM_ARRAY_TASK_ID:-0}")
if [[ -n "${GRANRHEO_TLS_CA:-}" ]]; then
  worker_flags+=(--tls-ca "${GRANRHEO_TLS_CA}")
fi

echo "granrheo-workers: task ${SLURM_ARRAY_TASK_ID:-0} on $(hostname -s)," \
  "server ${GRANRHEO_SERVER}"
# The worker runs as a job step so that --signal=TERM@60 and scancel reach it directly; exec
# leaves no shell between Slurm and the step.
exec srun --ntasks=1 --cpus-per-task="${SLURM_CPUS_PER_TASK:-1}" "${worker}" "${worker_flags[@]}"

#!/bin/bash
# clpsweep-worker.sbatch: clpsweep workers as a Slurm batch job, one worker per
# allocated node, each running its points on every CPU the job was given.
#
#   export CLPSWEEP_COORDINATOR=service-node:7461
#   export CLPSWEEP_WORKER_TOKEN_FILE=/shared/clpsweep/worker.token     # mode 0600
#   sbatch clpsweep-worker.sbatch                       # one whole node
#   sbatch --nodes=4 clpsweep-worker.sbatch             # four nodes, one job
#   sbatch --array=1-16%8 clpsweep-worker.sbatch        # elastic: up to 8 at a time
#   sbatch --array=1-32 --oversubscribe --cpus-per-task=4 clpsweep-worker.sbatch
#                                                       # small pieces of shared nodes
#
# sbatch passes the submitting shell's environment to the job (--export=ALL),
# so the variables above may also be given as --export=ALL,NAME=value,...
#
# Environment:
#   CLPSWEEP_COORDINATOR        host:port of clpsweep-server (required)
#   CLPSWEEP_WORKER_TOKEN_FILE  the worker token, on a filesystem every node
#                               mounts, readable by the job's user only (required)
#   CLPSWEEP_WORKER_BIN         the clpsweep-worker binary; else
#   CLPSWEEP_BIN_DIR            the directory holding it; else it is looked up in PATH
#   CLPSWEEP_WORKER_THREADS     threads per worker (default: every CPU of the task)
#   CLPSWEEP_WORKER_GRACE       seconds to finish the jobs in hand after SIGTERM
#                               before handing them back (default 90; keep it
#                               below the 120 s of --signal)
#   CLPSWEEP_WORKER_ARGS        more worker options, split on spaces
#                               (for example "--tls-ca /shared/clpsweep/ca.pem --quiet")
#
# The job asks for whole nodes (--exclusive) by default. On the command line,
# --oversubscribe lifts that and --cpus-per-task=N sizes each worker instead;
# the options given to sbatch take precedence over the #SBATCH lines below.
#
# Stopping. A worker that gets SIGTERM takes no new leases, finishes the jobs
# in hand within its grace period, hands back the rest and exits 0.
#  - Time limit: --signal=B:TERM@120 sends SIGTERM to this script 120 s before
#    the limit; the script passes it on to the worker steps with
#    `scancel --signal=TERM` (not to srun: srun answers SIGTERM by killing its
#    tasks outright).
#  - `scancel --signal=TERM JOBID` stops the workers the same way, by hand.
#  - Plain `scancel`, preemption and the time limit itself end the job: Slurm
#    sends SIGTERM to the workers itself and SIGKILL after KillWait. Nothing
#    a killed worker held is lost: its leases expire after the coordinator's
#    --lease-ttl, other workers lease the jobs again, and every result is
#    stored once.
#  - --requeue: after a node failure or a requeueing preemption Slurm runs the
#    job again from the start. A worker holds no state between runs, so a
#    requeued job simply joins the sweep again. Give --no-requeue to let such
#    a job end instead.
#
# Monitoring: squeue --name=clpsweep-worker; each job's log is
# clpsweep-worker-JOBID.out in the submission directory unless --output says
# otherwise.
#
#SBATCH --job-name=clpsweep-worker
#SBATCH --nodes=1
#SBATCH --ntasks-per-node=1
#SBATCH --exclusive
#SBATCH --time=08:00:00
#SBATCH --signal=B:TERM@120
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output=%x-%j.out

set -uo pipefail

fail() {
  echo "clpsweep-worker.sbatch: error: $*" >&2
  exit 1
}

[[ -n "${SLURM_JOB_ID:-}" ]] || fail "run this script with sbatch, not directly"
[[ -n "${CLPSWEEP_COORDINATOR:-}" ]] ||
  fail "CLPSWEEP_COORDINATOR is not set: export CLPSWEEP_COORDINATOR=HOST:PORT before sbatch"
[[ -n "${CLPSWEEP_WORKER_TOKEN_FILE:-}" ]] ||
  fail "CLPSWEEP_WORKER_TOKEN_FILE is not set: export it with the path of the worker token"
[[ -f "$CLPSWEEP_WORKER_TOKEN_FILE" && -r "$CLPSWEEP_WORKER_TOKEN_FILE" ]] ||
  fail "cannot read the worker token file $CLPSWEEP_WORKER_TOKEN_FILE (on $(hostname))"

if [[ -n "${CLPSWEEP_WORKER_BIN:-}" ]]; then
  worker=$CLPSWEEP_WORKER_BIN
elif [[ -n "${CLPSWEEP_BIN_DIR:-}" ]]; then
  worker=$CLPSWEEP_BIN_DIR/clpsweep-worker
else
  worker=$(command -v clpsweep-worker) ||
    fail "clpsweep-worker is not in PATH; set CLPSWEEP_BIN_DIR or CLPSWEEP_WORKER_BIN"
fi
[[ -x "$worker" ]] || fail "$worker is not an executable clpsweep-worker"

# The CPUs of each task: --cpus-per-task when given, else the whole node.
cpus=${SLURM_CPUS_PER_TASK:-${SLURM_CPUS_ON_NODE:-1}}
threads=${CLPSWEEP_WORKER_THREADS:-$cpus}
nodes=${SLURM_JOB_NUM_NODES:-1}
grace=${CLPSWEEP_WORKER_GRACE:-90}
read -r -a extra <<<"${CLPSWEEP_WORKER_ARGS:-}"

# Runs on each node, as the step's task: pins the OpenMP threads only where
# that is safe, that is when the task may use no more CPUs than it has
# threads. Without a CPU binding by Slurm (TaskPlugin=task/none) two workers
# sharing a node would otherwise pin their threads to the same cores.
# $(hostname) is the node's, so every worker has its own id.
# shellcheck disable=SC2016  # expanded by the step's shell, on each node
step='
threads=$1; shift
export OMP_NUM_THREADS=$threads
if [[ -z "${OMP_PROC_BIND:-}" ]]; then
  allowed=$(env -u OMP_NUM_THREADS -u OMP_THREAD_LIMIT nproc)
  if (( allowed <= threads )); then
    export OMP_PROC_BIND=close OMP_PLACES=${OMP_PLACES:-threads}
  else
    export OMP_PROC_BIND=false
  fi
fi
exec "$@" --worker-id "slurm-${SLURM_JOB_ID}-${SLURM_ARRAY_TASK_ID:-0}-$(hostname)"
'

srun_args=(--nodes="$nodes" --ntasks="$nodes" --ntasks-per-node=1 --cpus-per-task="$cpus"
  --kill-on-bad-exit=0)
((nodes > 1)) && srun_args+=(--label)

echo "clpsweep-worker.sbatch: job $SLURM_JOB_ID${SLURM_ARRAY_TASK_ID:+ (array task $SLURM_ARRAY_TASK_ID)}:" \
  "$nodes node(s), $threads thread(s) each, coordinator $CLPSWEEP_COORDINATOR," \
  "restart ${SLURM_RESTART_COUNT:-0}"

# SIGTERM to this script alone is the warning of --signal=B:TERM (or
# `scancel --batch`): hand it on to the worker steps, once. When the whole
# job is being ended (scancel, preemption, time limit), Slurm has signalled
# the steps itself and the job is no longer RUNNING; a second SIGTERM would
# make the workers quit without handing their jobs back.
stopping=0
# shellcheck disable=SC2317  # invoked by the trap
on_term() {
  ((stopping)) && return
  stopping=1
  local state
  state=$(scontrol -o show job "$SLURM_JOB_ID" 2>/dev/null |
    sed -n 's/.*JobState=\([A-Z_]*\).*/\1/p' | head -n 1)
  if [[ "$state" == RUNNING || -z "$state" ]]; then
    echo "clpsweep-worker.sbatch: SIGTERM: asking the workers to stop (grace ${grace} s)"
    scancel --signal=TERM "$SLURM_JOB_ID" ||
      echo "clpsweep-worker.sbatch: scancel --signal=TERM $SLURM_JOB_ID failed" >&2
  else
    echo "clpsweep-worker.sbatch: SIGTERM: job $state; Slurm is stopping the workers"
  fi
}
trap on_term TERM

srun "${srun_args[@]}" bash -c "$step" clpsweep-worker-step "$threads" \
  "$worker" --coordinator "$CLPSWEEP_COORDINATOR" \
  --token-file "$CLPSWEEP_WORKER_TOKEN_FILE" --threads "$threads" --grace "$grace" \
  "${extra[@]}" &
srun_pid=$!

# `wait` returns early whenever a trapped signal arrives: wait again until
# srun has ended, then once more for its own exit status.
while kill -0 "$srun_pid" 2>/dev/null; do
  wait "$srun_pid"
done
wait "$srun_pid"
rc=$?
echo "clpsweep-worker.sbatch: workers ended (srun exit $rc)"
exit "$rc"

#!/usr/bin/env bash
# A Slurm batch job that runs one mstz scene over MPI ranks, checkpoints before the job's
# wall-time limit and continues in a chain of resumed jobs (docs/cluster.md):
#
#   sbatch scripts/slurm-run.sh SCENE OUT [--set key=value ...]
#
# The first job runs SCENE into OUT; a job that finds OUT's checkpoint resumes it instead. Five
# minutes before the limit Slurm sends SIGTERM to the ranks (`--signal`): they finish the step,
# write a checkpoint and exit, and the job submits its successor (at most MSTZ_CHAIN jobs in all,
# counted in OUT/.mstz-chain). The #SBATCH lines are an example: ranks × threads per node as the
# nodes have cores; with the cache, no more ranks than library cells in use.
#
# Outside Slurm the same run line goes through `mpirun -np $MSTZ_RANKS` (default 2) with
# $MSTZ_MPIRUN_OPTIONS, and an interrupted run prints the command that continues it.
#
# Environment: MSTZ (the binary, default target/release/mstz of an `--features mpi` build),
# MSTZ_THREADS (threads per rank; default SLURM_CPUS_PER_TASK, else 1), MSTZ_MEMORY_GB (the
# memory a node gives the job, in GiB; default the allocation Slurm names), MSTZ_CHAIN (default
# 10), MSTZ_STOP_GRACE_S (seconds a step may go on after SIGTERM before it is abandoned for the
# last checkpoint; mstz's default is 5).
#
#SBATCH --job-name=mstz
#SBATCH --nodes=1
#SBATCH --ntasks-per-node=4
#SBATCH --cpus-per-task=8
#SBATCH --time=24:00:00
#SBATCH --signal=TERM@300
#SBATCH --output=%x-%j.out
set -euo pipefail

if [ $# -lt 2 ]; then
    echo "usage: sbatch scripts/slurm-run.sh SCENE OUT [--set key=value ...]" >&2
    exit 2
fi
scene=$1
out=$2
shift 2
mstz=${MSTZ:-target/release/mstz}
threads=${MSTZ_THREADS:-${SLURM_CPUS_PER_TASK:-1}}
chain=${MSTZ_CHAIN:-10}
# (the allocation per node, in GiB, where Slurm gives one and the user named none)
if [ -z "${MSTZ_MEMORY_GB:-}" ] && [ -n "${SLURM_MEM_PER_NODE:-}" ]; then
    export MSTZ_MEMORY_GB=$((SLURM_MEM_PER_NODE / 1024))
fi

if [ -n "${SLURM_JOB_ID:-}" ]; then
    launch=(srun --kill-on-bad-exit=1)
else
    # shellcheck disable=SC2206 # the options are words for mpirun
    launch=(mpirun ${MSTZ_MPIRUN_OPTIONS:-} -np "${MSTZ_RANKS:-2}")
fi
if [ -f "$out/checkpoint.mstzckpt" ]; then
    args=(run --resume "$out")
else
    args=(run "$scene" --out "$out" "$@")
fi

set +e
"${launch[@]}" "$mstz" "${args[@]}" --threads "$threads"
status=$?
set -e

# An interrupted run says so in its summary (mpirun reports the ranks' exit status as its own).
if grep -q '"status": *"interrupted"' "$out/summary.json" 2>/dev/null; then
    jobs_run=$(($(cat "$out/.mstz-chain" 2>/dev/null || echo 0) + 1))
    echo "$jobs_run" >"$out/.mstz-chain"
    if [ -z "${SLURM_JOB_ID:-}" ]; then
        echo "interrupted: continue with: $0 $scene $out" >&2
    elif [ "$jobs_run" -lt "$chain" ]; then
        sbatch "$0" "$scene" "$out" "$@"
    else
        echo "interrupted after $jobs_run jobs (MSTZ_CHAIN=$chain): resubmit to continue" >&2
    fi
    exit 0
fi
exit "$status"

#!/bin/bash
# A gain map over several GPU hosts on a Slurm cluster: one task per host, every task runs the same
# command; JAX's multi-controller runtime finds its peers through Slurm's variables (--distributed),
# every task computes its share of the chunks into OUT.partial/ (which must be on a shared file
# system), and task 0 assembles and writes OUT.  If a task dies, the others are ended after the
# heartbeat timeout; submitting the same script again computes only the missing chunks.
#SBATCH --job-name=spong-mj-map
#SBATCH --nodes=4
#SBATCH --ntasks-per-node=1
#SBATCH --gpus-per-node=8
#SBATCH --time=00:30:00
set -euo pipefail
srun python -m spong_mj.sweep --distributed --engine analytic \
  --kp 4:48:4096 --kd 1:15:4096 --out "$SLURM_SUBMIT_DIR/sweeps/sigma1_4096.npz" --no-progress

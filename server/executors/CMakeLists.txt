# Executors that run dolsimd's queued runs somewhere else than its worker threads.
# slurm/  sbatch --array jobs of `dolsim worker` (issue 12; docs/cluster.md)
add_subdirectory(slurm)

# Through Slurm (snakemake-executor-plugin-slurm): one sbatch job per rule instance, with the
# threads, memory and runtime each rule declares in config.yaml. Set the partition and account
# for your cluster here or with --default-resources.
executor: slurm
jobs: 100
keep-going: true
rerun-incomplete: true
latency-wait: 30
default-resources:
  slurm_partition: "debug"

# On Kubernetes (snakemake-executor-plugin-kubernetes): each job a pod running the container that
# Containerfile builds, inputs and outputs through the default storage provider. Set the
# namespace, image and storage prefix for your cluster.
executor: kubernetes
jobs: 50
keep-going: true
kubernetes-namespace: medxr
container-image: ghcr.io/medxr/medxr-headless:latest
default-storage-provider: s3
default-storage-prefix: s3://medxr-cohorts

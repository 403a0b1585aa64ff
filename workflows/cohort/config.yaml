# The cohort: a folder (KiTS layout: CASE/segmentation.nii.gz and CASE/imaging.nii.gz; or label
# maps as .nii/.nii.gz/.nrrd files directly in it, one case each), or a CSV manifest with the
# columns case,image,labels[,plan]. Paths are relative to where snakemake runs.
cohort: cohort
manifest: ""
# Where every case's surfaces and metrics go, and the cohort's tables, plots and report.
out: results
# Marching cubes of the mask (mc) or one of the NIfTI-to-mesh paper's pipelines.
pipeline: model3
# Weights of Dice and voxel accuracy in A_total.
weights: [0.5, 0.5]
# The medxr binary (on PATH, or a path).
medxr: medxr
# Per-rule threads and resources, for schedulers to pack jobs; runtime in minutes.
resources:
  describe: {threads: 1, mem_mb: 1000, runtime: 5}
  surfaces: {threads: 2, mem_mb: 4000, runtime: 60}
  drr: {threads: 2, mem_mb: 4000, runtime: 30}
  aggregate: {threads: 1, mem_mb: 2000, runtime: 10}

//! `medxr convert`: a volume rewritten as NRRD or NIfTI-1 with its geometry and values.

use crate::cli::ConvertArgs;

pub fn run(args: ConvertArgs) -> Result<(), String> {
    let name = args
        .out
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    if let Ok(out) = args.out.canonicalize()
        && args
            .input
            .canonicalize()
            .is_ok_and(|i| out == i || out.starts_with(&i))
    {
        return Err(format!(
            "{}: refusing to overwrite the input",
            args.out.display()
        ));
    }
    let source = crate::cli::SourceArgs {
        path: Some(args.input.clone()),
        frame: args.frame,
        series: args.series.clone(),
        phantom_grid: None,
    };
    let volume = crate::load_volume(&source)?;
    if name.ends_with(".nrrd") {
        medxr_volume::write::write_nrrd(&volume, &args.out, true)?;
    } else if name.ends_with(".nii.gz") {
        medxr_volume::write::write_nifti(&volume, &args.out, true)?;
    } else if name.ends_with(".nii") {
        medxr_volume::write::write_nifti(&volume, &args.out, false)?;
    } else {
        return Err(format!(
            "{}: the output must end in .nrrd, .nii or .nii.gz",
            args.out.display()
        ));
    }
    println!("wrote {}", args.out.display());
    Ok(())
}
